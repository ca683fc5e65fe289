"""What each protocol measures: name (a pattern over `{axis}` where it is per axis) and unit.

The profile loader checks every `protocols.<name>.limits` key against these, so a misspelt limit is
refused instead of silently unlimited; the protocols' tests check that they measure only what is
declared here. Kept free of imports so `profile.py` can use it.
"""

from __future__ import annotations

import re

MEASUREMENTS = {
    "paper-sim": (("pitch_overshoot_pct", "%"), ("pitch_settling_time_s", "s"),
                  ("pitch_coupling_rms_deg", "deg"), ("pitch_coupling_peak_deg", "deg"),
                  # the claims (paper_claims.py), recorded per friction scale as `<name>@friction_<scale>`
                  ("decoupling_coupling_reduction_pct", "%"), ("smc_cmac_coupling_margin_pct", "%"),
                  ("smc_cmac_overshoot_margin_pct", "%")),
    "pointing-accuracy": (("{axis}_pointing_rms_arcsec", "arcsec"), ("{axis}_pointing_peak_arcsec", "arcsec"),
                          ("{axis}_pointing_dynamic_rms_arcsec", "arcsec"),
                          ("{axis}_pointing_dynamic_peak_arcsec", "arcsec"),
                          ("{axis}_holding_rms_arcsec", "arcsec"), ("{axis}_estimate_drift_rms_arcsec", "arcsec")),
    "tracking": (("{axis}_tracking_rms_deg", "deg"), ("{axis}_tracking_peak_deg", "deg"),
                 ("{axis}_overshoot_pct", "%"), ("{axis}_settling_time_s", "s"),
                 ("{axis}_steady_state_error_deg", "deg"), ("{axis}_coupling_rms_deg", "deg")),
    "identify": (("{axis}_inertia_kg_m2", "kg·m²"), ("{axis}_n_k_t_Nm_A", "N·m/A"), ("{axis}_n_k_e_V_s_rad", "V·s/rad"),
                 ("{axis}_R_ohm", "Ω"), ("{axis}_viscous_Nm_s_rad", "N·m·s/rad"), ("{axis}_coulomb_Nm", "N·m"),
                 ("{axis}_breakaway_Nm", "N·m"), ("{axis}_torque_fit_rms_pct", "%"),
                 ("{axis}_torque_validation_rms_pct", "%"), ("{axis}_voltage_validation_rms_pct", "%")),
    "isolation": (("{axis}_attenuation_worst_db", "dB"), ("{axis}_attenuation_{hz}hz_db", "dB")),
}
BAND_LIMITS = {"isolation": (("{axis}_attenuation_db", "dB"),)}  # limits given per frequency band: the
# quantity without its frequency (`protocols.isolation.limits[i].limits`)
HIGHER_IS_BETTER = {"isolation": ("{axis}_attenuation_worst_db", "{axis}_attenuation_{hz}hz_db")}  # all else:
# lower is better (errors, times, overshoots)
FREQUENCY = r"\d+(?:\.\d+)?(?:e[+-]?\d+)?"  # `{hz}` in a name: the frequency as Python's `{:g}` writes it
AXES_MEASURED = ("pitch", "roll")  # the axes a per-axis measurement can name
PROTOCOL_AXES = {"identify": ("roll", "pitch", "azimuth")}  # protocols measuring other axes than those


def axes(protocol: str) -> tuple:
    """The axes `protocol`'s per-axis measurements can name."""
    return PROTOCOL_AXES.get(protocol, AXES_MEASURED)


def declared(protocol: str, name: str) -> bool:
    """Whether `protocol` declares a measurement called `name`."""
    return _matches(MEASUREMENTS.get(protocol, ()), protocol, name)


def band_declared(protocol: str, name: str) -> bool:
    """Whether `name` is a quantity `protocol` takes limits on per frequency band."""
    return _matches(BAND_LIMITS.get(protocol, ()), protocol, name)


def higher_is_better(protocol: str, name: str) -> bool:
    """Whether a larger value of `name` is better (an attenuation); every other measurement is an
    error, a time or an overshoot."""
    return _matches(((p, "") for p in HIGHER_IS_BETTER.get(protocol, ())), protocol, name)


def _matches(patterns, protocol: str, name: str) -> bool:
    axes_re = "|".join(axes(protocol))
    return any(re.fullmatch(re.escape(pattern).replace(re.escape("{axis}"), f"(?:{axes_re})")
                            .replace(re.escape("{hz}"), FREQUENCY), name) for pattern, _ in patterns)


def names(protocol: str) -> str:
    """The declared patterns, for a message."""
    return ", ".join(pattern for pattern, _ in MEASUREMENTS[protocol])
