"""The path a cyclic synchronous position drive's twin moves its axis along over one SYNC period.

Over the period that starts at the SYNC where the drive applies a target, the axis follows the cubic
Hermite from its position and rate at that SYNC to (target position, velocity offset) at the period's
end. The rig prescribes it to the plant, which asks for it at its RK4 stage times.
"""


class HermiteSegment:
    """Cubic Hermite from (p0, v0) at `t0_s` to (p1, v1) at `t0_s + period_s`; called with t_s it
    gives (θ rad, θ' rad/s, θ'' rad/s²) — position, rate and a linear acceleration."""

    __slots__ = ("t0_s", "period_s", "p0_rad", "v0_rad_s", "p1_rad", "v1_rad_s", "_c2", "_c3")

    def __init__(self, t0_s, period_s, p0_rad, v0_rad_s, p1_rad, v1_rad_s):
        self.t0_s, self.period_s = t0_s, period_s
        self.p0_rad, self.v0_rad_s, self.p1_rad, self.v1_rad_s = p0_rad, v0_rad_s, p1_rad, v1_rad_s
        step, T = p1_rad - p0_rad, period_s
        self._c2 = 3.0 * step - (2.0 * v0_rad_s + v1_rad_s) * T   # p(s) = p0 + v0 T s + c2 s² + c3 s³
        self._c3 = -2.0 * step + (v0_rad_s + v1_rad_s) * T

    def __repr__(self) -> str:
        return (f"HermiteSegment(t0 {self.t0_s} s, {self.period_s} s: ({self.p0_rad}, {self.v0_rad_s}) "
                f"-> ({self.p1_rad}, {self.v1_rad_s}))")

    def __call__(self, t_s: float):
        T, c2, c3 = self.period_s, self._c2, self._c3
        s = (t_s - self.t0_s) / T
        v0T = self.v0_rad_s * T
        return (self.p0_rad + s * (v0T + s * (c2 + s * c3)),
                (v0T + s * (2.0 * c2 + 3.0 * c3 * s)) / T,
                (2.0 * c2 + 6.0 * c3 * s) / (T * T))

    def samples(self, times):
        """[*self(t) for t in times]: the same floats, flat (θ, θ', θ'' of each time in turn), in
        one call (the plant asks for its 9 RK4 stage times each step)."""
        t0, T, c2, c3, p0 = self.t0_s, self.period_s, self._c2, self._c3, self.p0_rad
        v0T, c2x2, c3x3, c3x6, TT = self.v0_rad_s * T, 2.0 * c2, 3.0 * c3, 6.0 * c3, T * T
        out = []
        for t in times:
            s = (t - t0) / T
            out += (p0 + s * (v0T + s * (c2 + s * c3)), (v0T + s * (c2x2 + c3x3 * s)) / T, (c2x2 + c3x6 * s) / TT)
        return out
