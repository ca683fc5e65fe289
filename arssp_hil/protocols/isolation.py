"""`isolation`: disturbance isolation over frequency — the stabilization field's main figure (SPEC §6).

The turntable drives a sine of `amplitude_deg` on one of its axes (its own SINE mode), one frequency
after another, first on each axis of `axes`, while the platform holds the camera still in inertial
space (as in pointing-accuracy: every axis controls its frame's inertial angle to 0). Per frequency
the boresight residual's amplitude (autocollimator: X for pitch, Y for roll) is compared with the
base motion's (the turntable's reported angle of that axis): the attenuation 20·log10(base / residual)
in dB, positive when the residual is below the base motion; the higher, the better the platform
isolates the camera from the base (78.9 dB: the residual 78.9 dB below the base motion).

Amplitude estimation (`metrics.sine_amplitude`): after `settle_cycles` whole periods (the sine's
start-up and the platform's transient), `cycles_per_point` whole periods are fitted by least squares
with sine and cosine at the known frequency plus an offset and a linear drift; the amplitude is
√(a² + b²). The residual is the autocollimator's valid readings (25 Hz), timed by their place in its
stream (`_Trace`); the base is the turntable's reported angle, read every `BASE_POLL_CYCLES` cycles
(split phase, timed by the cycle its reply was taken in: `_Trace`).

Between frequencies the axis returns to 0 in POS mode. A frequency the turntable cannot drive at
the amplitude (peak angle, rate or acceleration beyond its limits in drivers/turntable_commands.yaml)
is refused before anything starts (exit 2, naming the frequency and the limit).

Measurements: per axis and frequency `<axis>_attenuation_<f>hz_db`, with the limits of the profile's
frequency band holding f (`limits: [{band_hz: [low, high], limits: {<axis>_attenuation_db: [lo, hi]}}]`,
a band holds low ≤ f < high); per axis `<axis>_attenuation_worst_db`, the lowest attenuation over the
frequencies (no limits: the band limits judge each point). The variant's `isolation` rows hold
every point (`isolation_record.py` `IsolationPoint`).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from arssp_hil.drivers.serial_tables import turntable_table
from arssp_hil.errors import UsageError
from arssp_hil.profile.vocabulary import ListOf, Num, Str, Vec, join_path
from arssp_hil.protocols import metrics
from arssp_hil.protocols.boresight_hold import REFS, RESIDUAL_COMPONENT, move_axis
from arssp_hil.protocols.isolation_record import (IsolationBand, IsolationPlan, IsolationPoint, IsolationRecord,
                                                  IsolationVariant)
from arssp_hil.protocols.measurement import measure
from arssp_hil.protocols.plugin import LIMITS, MAX_DURATION_S, Protocol
from arssp_hil.runtime.session import VariantSession
from arssp_hil.runtime.turntable_queue import remote_arming
from arssp_hil.units import deg_to_rad

BASE_POLL_CYCLES = 10  # the turntable's angle read every 10 ms of bench time (≥ 25 per period at 4 Hz)
START_SETTLE_S = 0.5  # the platform settles on its inertial hold before the first sine
RETURN_RATE_DEG_S = 20.0  # the axis back to 0 between frequencies


def max_frequency_hz(amplitude_rad: float, limits: dict) -> tuple[float, str]:
    """The highest sine frequency the turntable drives at `amplitude_rad`, and the limit that sets it."""
    rate = deg_to_rad(float(limits["max_rate_deg_s"]))
    accel = deg_to_rad(float(limits["accel_deg_s2"]))
    by_rate, by_accel = rate / amplitude_rad / (2 * math.pi), math.sqrt(accel / amplitude_rad) / (2 * math.pi)
    if by_rate < by_accel:
        return by_rate, f"max rate {float(limits['max_rate_deg_s']):g}°/s"
    return by_accel, f"max acceleration {float(limits['accel_deg_s2']):g}°/s²"


def check_frequencies(cfg: dict, limits: dict) -> None:
    """UsageError naming each frequency the turntable cannot drive at the amplitude, and the limit."""
    amplitude_deg = float(cfg["amplitude_deg"])
    if amplitude_deg > float(limits["angle_deg"]):
        raise UsageError(f"protocols.isolation.amplitude_deg: {amplitude_deg:g}° beyond the turntable's "
                         f"range of motion ±{float(limits['angle_deg']):g}°")
    top_hz, limit = max_frequency_hz(deg_to_rad(amplitude_deg), limits)
    beyond = [f for f in cfg["frequencies_hz"] if f > top_hz * (1.0 + 1e-9)]
    if beyond:
        raise UsageError(f"protocols.isolation.frequencies_hz: {', '.join(f'{f:g} Hz' for f in beyond)} beyond "
                         f"the turntable's {limit} at amplitude {amplitude_deg:g}° (at most {top_hz:.3g} Hz)")


def _measure_point(loop, tt, ac, axis, frequency_hz, cfg) -> IsolationPoint:
    """One frequency on one axis: the sine, its settle periods, the fitted periods, back to 0."""
    amplitude_rad = deg_to_rad(cfg["amplitude_deg"])
    period_cycles = 1.0 / frequency_hz / loop.dt_s
    tt.setting("set_mode", axis, "SINE")
    tt.setting("set_sine", axis, amplitude_rad, frequency_hz)
    loop.run(int(round(cfg["settle_cycles"] * period_cycles)), REFS)
    trace = _Trace(ac, tt, axis)
    loop.run(int(round(cfg["cycles_per_point"] * period_cycles)), REFS, on_cycle=trace.on_cycle)
    trace.close()
    tt.setting("set_mode", axis, "POS")
    move_axis(loop, tt, axis, 0.0, deg_to_rad(RETURN_RATE_DEG_S), loop.dt_s)
    base = metrics.sine_amplitude(*trace.base(), frequency_hz)
    residual = metrics.sine_amplitude(*trace.residual(), frequency_hz)
    attenuation_db = 20.0 * math.log10(base / residual) if base > 0 and residual > 0 else math.nan
    return IsolationPoint(axis=axis, frequency_hz=float(frequency_hz), base_amplitude_rad=base,
                          residual_amplitude_rad=residual, attenuation_db=attenuation_db)


class _Trace:
    """The fitted periods' samples: the autocollimator's readings and the turntable's angle every
    BASE_POLL_CYCLES cycles, each in bench time.

    The angle is asked split phase through the session's `TurntableQueue` (`tt`; no realtime cycle
    waits for the line), one read at a time (a slot whose last read is still on its way is skipped),
    and timed by the cycle its reply was taken in: in lockstep the cycle whose state it reports, as
    the still-base interval's end is (docs/decisions/turntable-queue.md); in realtime the latest
    the device can have read it, late by at most the reply's transfer and a cycle — a lag the same
    for every sample shifts only the fitted phase, never the amplitude. A reply taken after the
    fitted periods (`close`) is not theirs and is left out.

    A reading's time is its place in the instrument's stream — line n of the window at n / rate_hz —
    anchored where the earliest-read line says (no line is read before it is written): on an
    external backend a line reaches the bench a varying number of cycles after it was measured, and
    that lag would otherwise jitter the phase. In process in lockstep every line is read in the cycle
    that wrote it, and both give the same times."""

    def __init__(self, ac, tt, axis):
        self.ac, self.tt, self.axis = ac, tt, axis
        self.k = RESIDUAL_COMPONENT[axis]
        self.period_s = 1.0 / float(ac.rate_hz)
        self.first = self.counter = ac.counter
        self.seen = []  # (counter, bench time of the cycle that read it, value rad) of the valid readings
        self.base_t, self.base_rad = [], []
        self._asked = None  # the Reply of the angle read in progress
        self._open = True

    def on_cycle(self, loop) -> None:
        if self.ac.counter != self.counter:
            samples = self.ac.samples_since(self.counter)
            self.counter = samples[-1].counter
            self.seen += [(s.counter, loop.t_s, (s.x_rad, s.y_rad)[self.k]) for s in samples if s.valid]
        if loop.cycle % BASE_POLL_CYCLES == 0 and (self._asked is None or self._asked.done):
            self._asked = self.tt.query("position", self.axis, self._angle_read)

    def _angle_read(self, loop, reply) -> None:
        if self._open:
            self.base_t.append(reply.cycle * loop.dt_s)
            self.base_rad.append(reply.value)

    def close(self) -> None:
        """The fitted periods are over: later replies are not theirs."""
        self._open = False

    def base(self):
        return np.array(self.base_t), np.array(self.base_rad)

    def residual(self):
        if not self.seen:
            return np.array([]), np.array([])
        counter, t_read, value = (np.array(c, dtype=float) for c in zip(*self.seen))
        stream_s = (counter - self.first) * self.period_s
        return stream_s + np.min(t_read - stream_s), value


def band_limits(bands: list[IsolationBand], frequency_hz: float) -> dict:
    """The limits of the band holding `frequency_hz` (low ≤ f < high), else none."""
    for band in bands:
        low, high = band.band_hz
        if low <= frequency_hz < high:
            return band.limits
    return {}


def point_name(axis: str, frequency_hz: float) -> str:
    return f"{axis}_attenuation_{frequency_hz:g}hz_db"


def _bands(cfg: dict) -> list[IsolationBand]:
    return [IsolationBand(tuple(b["band_hz"]), {k: tuple(v) for k, v in b["limits"].items()}) for b in cfg["limits"]]


def evaluate(points: list[IsolationPoint], axes, bands: list[IsolationBand]):
    """Per point of `axes` its attenuation with its band's limits; per axis the worst (lowest) attenuation."""
    out = []
    for axis in axes:
        mine = [p for p in points if p.axis == axis]
        for p in mine:
            limits = band_limits(bands, p.frequency_hz).get(f"{axis}_attenuation_db")
            out.append(measure(point_name(axis, p.frequency_hz), p.attenuation_db, "dB",
                               {point_name(axis, p.frequency_hz): limits} if limits else None))
        values = [p.attenuation_db for p in mine]
        worst = min(values) if values and all(math.isfinite(v) for v in values) else math.nan
        out.append(measure(f"{axis}_attenuation_worst_db", worst, "dB"))
    return out


class Isolation(Protocol):
    name = "isolation"
    description = "base sines over frequency; boresight residual against base motion"
    bench_time = "114 s"
    listed = 50
    measurements = (("{axis}_attenuation_worst_db", "dB"), ("{axis}_attenuation_{hz}hz_db", "dB"))
    band_limits = (("{axis}_attenuation_db", "dB"),)  # `protocols.isolation.limits[i].limits`: the
    # quantity without its frequency
    higher_is_better = ("{axis}_attenuation_worst_db", "{axis}_attenuation_{hz}hz_db")
    schema = {"axes": ListOf(Str(("pitch", "roll")), nonempty=True),
              "frequencies_hz": Vec(0, Num(positive=True), ordered=True), "amplitude_deg": Num(positive=True),
              "cycles_per_point": Num(low=1, high=1000, integer=True), "settle_cycles": Num(low=0, high=100, integer=True),
              "limits": ListOf({"band_hz": Vec(2, Num(low=0), ordered=True), "limits": LIMITS})}
    record_type = IsolationRecord
    variant_type = IsolationVariant

    def check_section(self, cfg, problems) -> None:
        """Distinct frequencies within MAX_DURATION_S, bands that do not overlap, declared limits."""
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
                if not self.declares_band_limit(key):
                    problems.append(f"{join_path(f'{path}.limits[{i}].limits', key)}: isolation takes no band "
                                    f"limit of that name; it takes {', '.join(p for p, _ in self.band_limits)} "
                                    f"(axis: {' or '.join(self.axes)})")

    def preflight(self, data: dict) -> None:
        """Before anything starts: every frequency within the turntable's limits at the amplitude, and an
        amplitude the platform's axes can compensate."""
        cfg = data["protocols"]["isolation"]
        for axis in cfg["axes"]:
            reach_deg = min(-data["axes"][axis]["limits_deg"][0], data["axes"][axis]["limits_deg"][1])
            if cfg["amplitude_deg"] >= reach_deg:
                raise UsageError(f"protocols.isolation.amplitude_deg: {cfg['amplitude_deg']:g}° is beyond what the "
                                 f"platform's {axis} axis can compensate (axes.{axis}.limits_deg ±{reach_deg:g}°)")
        check_frequencies(cfg, turntable_table(data["devices"]["turntable"]).limits)

    def record_facts(self, opts, record: IsolationRecord) -> None:
        """What `report` needs to judge the completed points of a run cut off before its record closed."""
        cfg = opts.profile.data["protocols"]["isolation"]
        record.isolation_plan = IsolationPlan(
            axes=list(cfg["axes"]), frequencies_hz=[float(f) for f in cfg["frequencies_hz"]],
            bands=_bands(cfg))

    def run_variant(self, opts, variant, progress, stop, result: IsolationVariant) -> None:
        cfg = opts.profile.data["protocols"]["isolation"]
        points = result.isolation = []
        with VariantSession(opts, variant, result, stop, measure="inertial", instruments=True) as session:
            loop, tt, ac = session.loop, session.turntable, session.instruments.autocollimator
            tt.arm_interlock(remote_arming(opts.profile.data))
            for axis in ("roll", "pitch"):
                tt.setting("set_mode", axis, "POS")
            ac.start_continuous()
            loop.run(int(round(START_SETTLE_S / loop.dt_s)), REFS)
            progress.start(f"{variant.label}: isolation", len(cfg["axes"]) * len(cfg["frequencies_hz"]),
                           unit="points")
            for axis in cfg["axes"]:
                for frequency_hz in cfg["frequencies_hz"]:
                    point = _measure_point(loop, tt, ac, axis, frequency_hz, cfg)
                    points.append(point)
                    session.checkpoint()
                    progress.update(len(points), f"{axis} {frequency_hz:6.3g} Hz  attenuation "
                                                 f"{point.attenuation_db:6.1f} dB  t {loop.t_s:6.1f} s")
            progress.finish()
        result.measurements = evaluate(points, cfg["axes"], _bands(cfg))

    def rebuild(self, record: IsolationRecord) -> list:
        """A cut-off run's measurements for each axis whose frequencies all completed."""
        plan = record.isolation_plan
        if plan is None:
            return []
        out = []
        for v in record.variants:
            if v.measurements or v.completed:
                continue
            points = v.isolation or []
            done = [a for a in plan.axes if sum(1 for p in points if p.axis == a) == len(plan.frequencies_hz)]
            if done:
                out += [replace(m, variant=v.slug) for m in evaluate(points, done, plan.bands)]
        return out

    def completed_text(self, record, variant: IsolationVariant) -> str:
        return f", {len(variant.isolation or [])} frequency points completed"

    def report_sections(self, run, blocks) -> list:
        from arssp_hil.protocols import isolation_report  # matplotlib: only when reporting

        return isolation_report.sections(run, blocks)

    def plots(self, run, with_data, out, figures) -> list:
        from arssp_hil.protocols import isolation_report  # matplotlib: only when reporting

        return isolation_report.plots(run.variants, out, figures)


protocol = Isolation()
