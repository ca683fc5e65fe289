"""The SYNC-driven control cycle (SPEC §5), one code path for every backend and pacing.

Each cycle: pace → SYNC → read the cycle's frames (with a deadline) → `after_io` hooks (in-process
lockstep: the serial drivers catch up with their twins) → supervisor → state estimate →
references → control law → supervisor on the command → RPDOs out (voltages, and for prescribed axes
the reference for the end of the coming period) → one recorded row.
"""

from __future__ import annotations

import numpy as np

from arssp_hil.errors import BenchError


def evaluate(refs, t_s: float) -> np.ndarray:
    """Stack three axis references (callables t → (θ, θ', θ'')) at time t into a (3, 3) array, rows
    [θ, θ', θ''] per axis."""
    return np.array([ref(t_s) for ref in refs], dtype=float)


class ControlLoop:
    """Runs control cycles on a cycle I/O (`BareIO` or the CAN facade) and records each one."""

    def __init__(self, io, law, estimator, supervisor, recorder, pacer, dt_s, truth=None, prescribed=None):
        self.io = io
        self.law = law
        self.estimator = estimator
        self.supervisor = supervisor
        self.recorder = recorder
        self.pacer = pacer
        self.dt_s = dt_s
        self.truth = truth  # the in-process plant when there is one: base angles and boresight to record
        self.prescribed = dict(prescribed or {})  # axis index → t_s -> (θ, θ', θ''): CSP targets to send
        self.cycle = 0  # SYNCs sent
        self.completed = 0  # cycles run to the end and recorded
        self.last_u_V = np.zeros(3)
        self.last_estimate = None
        self.encoder_check = None  # an `EncoderGyroCheck` when the turntable reports the base angles
        self.hooks = []  # callables hook(loop) run between cycles: fault injection, device polls
        self.after_io = []  # callables hook(loop) run once the cycle's frames are in (serial settling)

    @property
    def t_s(self) -> float:
        return self.cycle * self.dt_s

    def run(self, n_cycles: int, refs, on_cycle=None) -> None:
        """Run `n_cycles` cycles tracking `refs` (three callables t → (θ, θ', θ''))."""
        for _ in range(n_cycles):
            self.step(refs)
            if on_cycle is not None:
                on_cycle(self)

    def step(self, refs) -> None:
        """One control cycle; a bench error raised in it carries the cycle's time as `t_s` (the
        record's fault time) unless it already has one."""
        try:
            self._cycle(refs)
        except BenchError as exc:
            if getattr(exc, "t_s", None) is None:
                exc.t_s = self.t_s
            raise

    def _cycle(self, refs) -> None:
        for hook in self.hooks:
            hook(self)
        self.pacer.wait()
        self.io.sync()
        self.cycle += 1
        t = self.t_s
        sample = self.io.collect(self.cycle)
        for hook in self.after_io:
            hook(self)
        self.supervisor.check_sample(t, sample.encoder_rad, sample.missing)
        if self.encoder_check is not None:
            self.encoder_check.observe(sample.encoder_rad, sample.gyro_rad_s, sample.missing)
        est = self.estimator.step(sample.encoder_rad, sample.gyro_rad_s)
        r = evaluate(refs, t)
        u = self.law.step(r, est)
        self.supervisor.check_command(t, u)
        self.supervisor.check_motion(t, sample.encoder_rad, u)
        self.io.send_voltages(u, self._targets(t + self.dt_s))
        self.last_u_V = u
        self.last_estimate = est
        self.recorder.write(self._row(t, r, sample, est, u))
        self.completed += 1

    def _targets(self, t_end_s):
        """([angle_rad] * 3, [rate_rad_s] * 3) of the prescribed axes at the end of the coming period
        (0 for the others)."""
        if not self.prescribed:
            return None
        angle, rate = [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]
        for j, fn in self.prescribed.items():
            angle[j], rate[j], _ = fn(t_end_s)
        return angle, rate

    def _row(self, t, r, sample, est, u):
        """The cycle's CSV row, of Python floats (the csv module writes them twice as fast as
        numpy scalars)."""
        if self.truth is not None:
            base = self.truth.base_state().angles_rad
            truth = [float(base[0]), float(base[1]), *self.truth.boresight_error_rad()]
        else:
            truth = [float("nan")] * 4
        return [t, *r[:, 0].tolist(), *sample.encoder_rad.tolist(), *est.theta_dot.tolist(),
                *sample.gyro_rad_s.tolist(), *np.asarray(u).tolist(), *sample.current_A.tolist(), *truth,
                len(sample.missing)]
