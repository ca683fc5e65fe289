"""What the controllers know of the plant (SPEC §5 "Controller knowledge").

Every controller, the decoupler, friction compensation and the CST torque conversion take their
inertias, motor constants and friction from `controller_model(data)`, never from `plant:`, which is
the simulated truth (read only where something simulates it). The controller model is

- the profile's `model:` section (same keys as `plant:`: `inertia_kg_m2`, `motors`, `friction`);
- or `plant:`'s values when `model:` is absent or `model: plant` (perfect knowledge; a profile with
  `backend: external` must say so explicitly, since on a rig there is no plant to copy);
- then scaled by `model_error:`, one positive factor per parameter (`MODEL_ERROR_KEYS`), for
  robustness runs: `inertia` scales every moment of inertia, `friction` the friction torques
  (F_c, F_m, k_v; not the speeds v_s, α), the others the motor constant of that name on every axis.
"""

from __future__ import annotations

import copy

MODEL_SECTIONS = ("inertia_kg_m2", "motors", "friction")
MODEL_ERROR_KEYS = ("inertia", "k_t", "k_e", "R_ohm", "b_m", "n", "friction")
FRICTION_TORQUE_KEYS = ("F_c_Nm", "F_m_Nm", "k_v_Nms")
PERFECT_KNOWLEDGE = "plant (perfect knowledge)"
PROFILE_MODEL = "profile model:"


def copies_plant(data: dict) -> bool:
    """True when the controllers' model is `plant:`'s values (no `model:`, or `model: plant`)."""
    return data.get("model", "plant") == "plant"


def controller_model(data: dict) -> dict:
    """The controllers' {inertia_kg_m2, motors, friction} of a validated profile dict (a new dict)."""
    source = data["plant"] if copies_plant(data) else data["model"]
    model = {key: copy.deepcopy(source[key]) for key in MODEL_SECTIONS}
    error = data.get("model_error") or {}
    if "inertia" in error:
        model["inertia_kg_m2"] = {axis: [float(v) * error["inertia"] for v in moments]
                                  for axis, moments in model["inertia_kg_m2"].items()}
    for motor in model["motors"].values():
        for key in ("k_t", "k_e", "R_ohm", "b_m", "n"):
            if key in error:
                motor[key] = float(motor[key]) * error[key]
    if "friction" in error:
        for friction in model["friction"].values():
            for key in FRICTION_TORQUE_KEYS:
                friction[key] = float(friction[key]) * error["friction"]
    return model


def controller_knowledge(data: dict) -> str:
    """What the run's controllers know, for the record and the report."""
    base = PERFECT_KNOWLEDGE if copies_plant(data) else PROFILE_MODEL
    error = data.get("model_error") or {}
    if not error:
        return base
    factors = ", ".join(f"{key}: {error[key]:g}" for key in MODEL_ERROR_KEYS if key in error)
    of = "plant" if copies_plant(data) else PROFILE_MODEL
    return f"model_error: {{{factors}}} on {of}"
