"""The profile's `protocols:` section: each protocol's schema fragment and the rules between its fields.

`schema()` is the `protocols` mapping of the profile schema; `check(protocols, problems)` appends one
message per inconsistency of a schema-valid `protocols` tree to `problems` (limits of quantities a
protocol does not measure, paper-sim's claims, isolation's bands and duration).
"""

from __future__ import annotations

from arssp_hil import AXES
from arssp_hil.profile.vocabulary import AnyMap, ListOf, Num, Str, Vec, join_path
from arssp_hil.protocols import catalog

PROTOCOL_NAMES = ("paper-sim", "pointing-accuracy", "tracking", "identify", "isolation")
MAX_DURATION_S = 3600.0  # a protocol's simulated time: an hour is 3.6 M cycles, far beyond any test
MAX_FRICTION_SCALE = 10.0  # paper-sim's claims: plant friction torques × at most this

_LIMITS = AnyMap(Vec(2, ordered=True))


def schema() -> dict:
    """The `protocols:` section of the profile schema: one mapping per protocol."""
    return {
        "paper-sim": {"duration_s": Num(positive=True, high=MAX_DURATION_S), "coupling_window_s": Vec(2, ordered=True),
                      "settling_band_pct": Num(positive=True),
                      "claims": {"friction_scales": Vec(0, Num(low=0, high=MAX_FRICTION_SCALE)),
                                 "binding_friction_scales": Vec(0, Num(low=0, high=MAX_FRICTION_SCALE))},
                      "limits": _LIMITS},
        "pointing-accuracy": {
            "axes": ListOf(Str(("pitch", "roll")), nonempty=True), "beta_deg": Vec(0, Num(low=-45, high=45)),
            "move_rate_deg_s": Num(positive=True), "settle_s": Num(positive=True),
            "window_s": Num(positive=True), "limits": _LIMITS,
        },
        "tracking": {
            "axes": ListOf(Str(("pitch", "roll")), nonempty=True), "amplitude_deg": Num(positive=True),
            "segment_s": Num(low=1.0, high=MAX_DURATION_S / 3), "sine_hz": Num(positive=True),
            "turntable_excitation": {"amplitude_deg": Num(low=0), "frequency_hz": Num(positive=True)},
            "settling_band_pct": Num(positive=True), "limits": _LIMITS,
        },
        "identify": {
            "axes": ListOf(Str(AXES), nonempty=True), "amplitude_fraction": Num(positive=True, high=0.9),
            "voltage_fraction": Num(positive=True, high=0.49), "multisine_s": Num(low=0.5, high=MAX_DURATION_S / 10),
            "validation_s": Num(low=0.5, high=MAX_DURATION_S / 10), "multisine_hz": Vec(2, Num(positive=True), ordered=True),
            "pass_rates_deg_s": Vec(0, Num(positive=True)), "pass_amplitude_deg": Num(positive=True),
            "coupled_s": Num(low=0, high=MAX_DURATION_S / 10),
            "bandwidth_hz": Num(positive=True, high=100.0), "abort_error_deg": Num(positive=True),
            "torque_constant": Str(("k_e", "prior")), "limits": _LIMITS,
        },
        "isolation": {
            "axes": ListOf(Str(("pitch", "roll")), nonempty=True),
            "frequencies_hz": Vec(0, Num(positive=True), ordered=True), "amplitude_deg": Num(positive=True),
            "cycles_per_point": Num(low=1, high=1000, integer=True), "settle_cycles": Num(low=0, high=100, integer=True),
            "limits": ListOf({"band_hz": Vec(2, Num(low=0), ordered=True), "limits": _LIMITS}),
        },
    }


def check(protocols: dict, problems: list) -> None:
    """The rules between the fields of a schema-valid `protocols` tree."""
    paper = protocols["paper-sim"]
    if paper["coupling_window_s"][1] > paper["duration_s"]:
        problems.append(f"protocols.paper-sim.duration_s: shorter than the coupling window "
                        f"{paper['coupling_window_s']} it measures, got {paper['duration_s']}")
    _check_paper_claims(paper, problems)
    for protocol in ("pointing-accuracy", "tracking", "identify"):
        for key in protocols[protocol]["limits"]:
            if not catalog.declared(protocol, key):
                problems.append(f"{join_path(f'protocols.{protocol}.limits', key)}: {protocol} measures no such quantity; "
                                f"it measures {catalog.names(protocol)} (axis: {' or '.join(catalog.axes(protocol))})")
    _check_isolation(protocols["isolation"], problems)


def _check_paper_claims(paper, problems):
    """paper-sim's claims: judged with friction off, which always binds; limits of declared names."""
    scales, binding = paper["claims"]["friction_scales"], paper["claims"]["binding_friction_scales"]
    where = "protocols.paper-sim.claims"
    if len(set(scales)) != len(scales):
        problems.append(f"{where}.friction_scales: each scale once, got {scales}")
    if 0 not in scales:
        problems.append(f"{where}.friction_scales: must include 0 (friction off, where a failing claim fails "
                        f"the run), got {scales}")
    if 0 not in binding:
        problems.append(f"{where}.binding_friction_scales: must include 0 (a claim failing with friction off "
                        f"always fails the run), got {binding}")
    if extra := [s for s in binding if s not in scales]:
        problems.append(f"{where}.binding_friction_scales: {extra} not among friction_scales {scales}")
    for key in paper["limits"]:
        if not catalog.declared("paper-sim", key):
            problems.append(f"{join_path('protocols.paper-sim.limits', key)}: paper-sim measures no such quantity; "
                            f"it measures {catalog.names('paper-sim')}")


def _check_isolation(cfg, problems):
    """isolation: distinct frequencies within MAX_DURATION_S, bands that do not overlap, declared limits."""
    path = "protocols.isolation"
    freqs = cfg["frequencies_hz"]
    if len(set(freqs)) != len(freqs):
        problems.append(f"{path}.frequencies_hz: each frequency once, got {freqs}")
    duration_s = len(cfg["axes"]) * sum((cfg["cycles_per_point"] + cfg["settle_cycles"]) / f for f in freqs)
    if duration_s > MAX_DURATION_S:
        problems.append(f"{path}: {duration_s:.0f} s of sines, beyond {MAX_DURATION_S:.0f} s (fewer low "
                        f"frequencies or cycles_per_point)")
    bands = sorted(band["band_hz"] for band in cfg["limits"])
    for (_, high), (low, _) in zip(bands, bands[1:]):
        if low < high:
            problems.append(f"{path}.limits: frequency bands overlap ({high:g} Hz > {low:g} Hz); a band holds "
                            f"low ≤ f < high")
    for i, band in enumerate(cfg["limits"]):
        for key in band["limits"]:
            if not catalog.band_declared("isolation", key):
                problems.append(f"{join_path(f'{path}.limits[{i}].limits', key)}: isolation takes no band limit of that name; "
                                f"it takes {', '.join(p for p, _ in catalog.BAND_LIMITS['isolation'])} "
                                f"(axis: {' or '.join(catalog.axes('isolation'))})")
