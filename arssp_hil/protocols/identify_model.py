"""`identify`'s prior (the profile's controller model) per axis, and the identified model.yaml.

Which moments of inertia make each axis's zero-angle diagonal M(0)_ii (SPEC §2): roll Jry+Jpy+Jyy,
pitch Jpx+Jyx, azimuth Jyz — three disjoint sets. Single-axis excitation at zero angles measures
only these sums: each set is scaled by identified/prior, keeping the prior's split inside it; Jrx,
Jrz and Jpz do not act at zero angles and stay at the prior. n is not separable from k_t, k_e: the
prior's n is kept and k_t, k_e are the identified n·k_t, n·k_e over it; the total viscous term is
split between b_m and k_v in the prior's ratio; L_H, v_s and α stay at the prior.
"""

from __future__ import annotations

import copy
from pathlib import Path

import yaml

from arssp_hil.control.knowledge import controller_model
from arssp_hil.control.nominal import AxisNominal
from arssp_hil.profile import builtin_names
from arssp_hil.safe_files import replace_text

AXIS_MOMENTS = {"roll": (("roll", 1), ("pitch", 1), ("azimuth", 1)), "pitch": (("pitch", 0), ("azimuth", 0)),
                "azimuth": (("azimuth", 2),)}


def prior_axes(data: dict) -> dict:
    """axis → {J, n_k_t, n_k_e, R_ohm, D, F_c, v_s} from the profile's controller model (never plant:)."""
    model = controller_model(data)
    out = {}
    for axis in AXIS_MOMENTS:
        nom = AxisNominal.from_profile(data, axis)
        fr = model["friction"][axis]
        out[axis] = {"J": nom.J_kg_m2, "n_k_t": nom.n * nom.k_t, "n_k_e": nom.n * nom.k_e, "R_ohm": nom.R_ohm,
                     "D": nom.b_m + float(fr["k_v_Nms"]), "F_c": float(fr["F_c_Nm"]), "v_s": float(fr["v_s_rad_s"])}
    return out


def prior_moments(data: dict) -> list:
    """The prior's nine moments (Jrx, Jry, Jrz, Jpx, Jpy, Jpz, Jyx, Jyy, Jyz)."""
    inertia = controller_model(data)["inertia_kg_m2"]
    return [float(v) for frame in ("roll", "pitch", "azimuth") for v in inertia[frame]]


def identified_model(data: dict, params: dict, moments=None) -> dict:
    """The prior model with each identified axis's parameters (`params`: axis → fit_axis's params);
    the nine `moments` of the regression (`identify_regressor`) when given, else each axis's set of
    moments scaled to its identified M(0)_ii."""
    model = copy.deepcopy(controller_model(data))
    prior = prior_axes(data)
    for axis, p in params.items():
        scale = p["J"] / prior[axis]["J"]
        for frame, k in AXIS_MOMENTS[axis]:
            model["inertia_kg_m2"][frame][k] *= scale
        motor, fr = model["motors"][axis], model["friction"][axis]
        n = float(motor["n"])
        b_share = float(motor["b_m"]) / prior[axis]["D"] if prior[axis]["D"] > 0 else 0.0
        motor.update(k_t=_sig(p["n_k_t"] / n), k_e=_sig(p["n_k_e"] / n), R_ohm=_sig(p["R_ohm"]),
                     b_m=_sig(p["D"] * b_share))
        fr.update(F_c_Nm=_sig(p["F_c"]), F_m_Nm=_sig(max(p["F_m"], p["F_c"])),
                  k_v_Nms=_sig(p["D"] * (1 - b_share)))
    if moments is not None:
        model["inertia_kg_m2"] = {frame: list(moments[3 * i: 3 * i + 3])
                                  for i, frame in enumerate(("roll", "pitch", "azimuth"))}
    model["inertia_kg_m2"] = {frame: [_sig(v) for v in values] for frame, values in model["inertia_kg_m2"].items()}
    for section in ("motors", "friction"):
        model[section] = {axis: {k: _sig(v) for k, v in values.items()} for axis, values in model[section].items()}
    return model


def _inertia_note(regression: dict | None) -> str:
    if regression is None:
        return ("# Inertia: each M(0)_ii's moments scaled together (the prior's split kept); Jrx, Jrz, Jpz "
                "do not act at zero angles: prior.")
    frac = ", ".join(f"{k} {v:.2f}" for k, v in regression["identified_fraction"].items())
    return (f"# Inertia: regression τ = Y π on all segments, {regression['directions_identified']} of 9 directions "
            f"identified; the rest at the prior. Identified fraction per moment (1 alone, 0 not): {frac}.")


def _sig(x: float) -> float:
    return float(f"{float(x):.6g}")


def write_model_yaml(path: Path, opts, model: dict, identified: list, torque_constant: str,
                     regression: dict | None = None) -> None:
    """RUN_DIR/model.yaml: a profile extending the one identify ran on, with the identified `model:`."""
    data, source = opts.profile.data, opts.profile.source
    extends = source if source in builtin_names() else str(Path(source).resolve())
    scale = ("k_t = k_e in SI (a BLDC torque motor): n·k_t taken as the identified n·k_e"
             if torque_constant == "k_e" else "n·k_t taken from the prior model (protocols.identify.torque_constant: prior)")
    header = [
        f"# Identified by `arssp-hil run identify` on profile {data['name']} ({source}), backend "
        f"{'bare' if opts.bare else data['backend']}, run {Path(opts.out_dir).name}.",
        f"# Axes identified: {', '.join(identified)}. Use: arssp-hil run ... --profile {path}",
        f"# Scale of J and n·k_t: {scale}. From voltage, current and angle alone J and n·k_t share one scale.",
        "# Identified: per axis R_ohm, n·k_e, the zero-angle inertia M(0)_ii, the total viscous b_m + k_v,",
        "# Coulomb F_c and (a lower bound of) breakaway F_m. Kept at the prior (the profile's model:):",
        "# n, L_H, the b_m/k_v split, v_s, alpha, and the moments of inertia as below.",
        _inertia_note(regression),
        "# --set overrides of the identify run are not carried over; model_error: is neutralized.",
    ]
    tree = {"name": f"{data['name']}-identified",
            "description": f"{data.get('description', data['name'])}; model identified by arssp-hil run identify",
            "extends": extends, "model": model}
    if data.get("model_error"):
        tree["model_error"] = {key: 1.0 for key in data["model_error"]}
    text = "\n".join(header) + "\n" + yaml.safe_dump(tree, sort_keys=False, default_flow_style=None)
    replace_text(path, text)  # a fresh file renamed over it: never written through a link
