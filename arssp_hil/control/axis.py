"""Per-axis controllers built by name from a profile's `controllers.<name>` block (SPEC §3).

`params` is one axis's block with its `per_axis` override already merged (see `axis_params`), plus
an optional `output_limit_V` (the control law passes the axis's voltage limit).
"""

from __future__ import annotations

import math

from arssp_hil.control.cmac import CMAC
from arssp_hil.control.cmac_control import CmacControl
from arssp_hil.control.nominal import AxisNominal
from arssp_hil.control.pid import PID
from arssp_hil.control.smc import SMC
from arssp_hil.errors import UsageError
from arssp_hil.units import deg_to_rad


def axis_params(block: dict, axis: str) -> dict:
    """`block` without `per_axis`, with `per_axis.<axis>` merged over it (nested dicts merged too)."""
    merged = {k: v for k, v in block.items() if k != "per_axis"}
    override = (block.get("per_axis") or {}).get(axis) or {}
    for key, value in override.items():
        if isinstance(value, dict) and isinstance(merged.get(key), dict):
            merged[key] = {**merged[key], **value}
        else:
            merged[key] = value
    return merged


def _pid(p: dict, dt_s: float, limit: float) -> PID:
    return PID(kp=p["kp"], ki=p["ki"], kd=p["kd"], dt_s=dt_s,
               derivative_filter_hz=p["derivative_filter_hz"],
               integral_limit_V=p["integral_limit_V"], output_limit_V=limit)


def _smc(p: dict, nominal: AxisNominal, limit: float) -> SMC:
    return SMC(nominal, c=p["c"], eta=p["eta"], delta0=p["delta0"], delta1=p["delta1"],
               output_limit_V=limit)


def build_cmac(p: dict) -> CMAC:
    """A CMAC from a profile's `cmac` block (input range in degrees there, radians here)."""
    return CMAC(levels=p["levels"], generalization=p["generalization"], memory=p["memory"],
                input_range_rad=[deg_to_rad(float(v)) for v in p["input_range_deg"]],
                eta=p["eta"], momentum=p["momentum"], learning=p["learning"],
                q=p["q"], beta=p["beta"])


def _cmac(feedback, p: dict, limit: float) -> CmacControl:
    return CmacControl(feedback, build_cmac(p["cmac"]), limit)


# name -> builder(params, nominal, dt_s, limit); the one list of controller names (profile, CLI)
_BUILDERS = {
    "pid": lambda p, nominal, dt_s, limit: _pid(p, dt_s, limit),
    "cmac-pid": lambda p, nominal, dt_s, limit: _cmac(_pid(p, dt_s, limit), p, limit),
    "smc": lambda p, nominal, dt_s, limit: _smc(p, nominal, limit),
    # the SMC unclipped: the composition clips the sum once
    "smc-cmac": lambda p, nominal, dt_s, limit: _cmac(_smc(p, nominal, math.inf), p, limit),
}
CONTROLLER_NAMES = tuple(_BUILDERS)


def build_axis_controller(name: str, params: dict, nominal: AxisNominal, dt_s: float):
    """The controller `name` (one of CONTROLLER_NAMES) for one axis; UsageError if unknown."""
    if name not in _BUILDERS:
        raise UsageError(f"unknown controller {name!r}; known controllers: {', '.join(CONTROLLER_NAMES)}")
    return _BUILDERS[name](params, nominal, dt_s, float(params.get("output_limit_V", math.inf)))
