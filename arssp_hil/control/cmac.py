"""A one-input CMAC (Albus) with the paper's learning variants (SPEC §3, paper eqs. 25–32).

Addressing. The input x (the axis reference, rad) is clipped to `input_range_rad` and quantized to
one of N = `levels` levels, k = round((x − lo)/(hi − lo) · (N − 1)). Level k activates the c =
`generalization` consecutive virtual cells k, k+1, …, k+c−1, so neighbouring levels share c − 1
cells. There are N + c − 1 virtual cells; if they do not fit in `memory`, they are hashed into
`memory` physical cells (multiplicative hash; colliding addresses then share a weight). The output
is the sum of the active weights, u_n = Σ w_i.

Learning from a target u (what the total control was, see the controllers), error ε = u − u_n:

    Δw_i = η ε g_i + α (w_i(k−1) − w_i(k−2)) + β (w̄ − w_i),   i over the c active cells

- plain: g_i = 1/c (the classic gradient rule) with momentum α;
- CA (credit assignment, eqs. 26–27): g_i = (1/(f_i + 1))^q / Σ_active (1/(f_j + 1))^q, f_i the
  number of times cell i was learned since `reset()` (counted before this update). Cells that have
  learned less take a larger share. q = 0 gives g_i = 1/c: exactly plain CMAC (same code path).
  The paper zeroes f "at the end of each learning process"; online there is no epoch, so f counts
  from the last reset.
- OS (optimized smoothness, eqs. 31–32): our reading of the β(w(k) − w(k−1)) term is the smoothness
  penalty between adjacent weights ("the adjacent weight change value is the smallest"), i.e. the
  weight-smoothing step that pulls each active weight toward the mean w̄ of the active weights.
  Σ(w̄ − w_i) = 0, so the term leaves the present output unchanged and only evens out the cells,
  which smooths the output between neighbouring inputs. (A temporal reading, β times the weight's own
  last change, would only duplicate the momentum term α.) β = 0 gives the non-OS variant.
- ca-os (eq. 32): both. `plain` and `ca` ignore β; `plain` and `os` ignore q.
"""

from __future__ import annotations

import numpy as np

from arssp_hil.errors import UsageError

LEARNING_VARIANTS = ("plain", "ca", "os", "ca-os")
_HASH_MULTIPLIER = 2654435761  # Knuth's multiplicative hash constant


class CMAC:
    """Quantize, address c cells, sum, learn; see the module docstring for the rules."""

    def __init__(self, levels: int, generalization: int, memory: int, input_range_rad,
                 eta: float, momentum: float, learning: str = "plain", q: float = 0.0,
                 beta: float = 0.0):
        if learning not in LEARNING_VARIANTS:
            raise UsageError(f"unknown CMAC learning variant {learning!r}; "
                             f"known variants: {', '.join(LEARNING_VARIANTS)}")
        self.levels, self.c = int(levels), int(generalization)
        if not 1 <= self.c <= self.levels:
            raise UsageError(f"CMAC generalization {self.c} must be in [1, levels={self.levels}]")
        self.lo, self.hi = (float(v) for v in input_range_rad)
        if not self.hi > self.lo:
            raise UsageError(f"CMAC input range {[self.lo, self.hi]} must be increasing")
        self.eta, self.alpha = float(eta), float(momentum)
        self.learning = learning
        self.q = float(q) if learning in ("ca", "ca-os") else None
        self.beta = float(beta) if learning in ("os", "ca-os") else 0.0
        virtual = self.levels + self.c - 1
        self.hashed = int(memory) < virtual
        self.size = int(memory) if self.hashed else virtual
        cells = np.arange(self.levels)[:, None] + np.arange(self.c)[None, :]
        if self.hashed:
            cells = (cells * _HASH_MULTIPLIER) % (2 ** 32) % self.size
        self._table = [tuple(int(v) for v in row) for row in cells]
        self._scale = (self.levels - 1) / (self.hi - self.lo)
        self._plain_shares = (1.0 / self.c,) * self.c
        self.reset()

    def reset(self) -> None:
        """Zero the weights, the learning counts and the momentum memory."""
        self._w = [0.0] * self.size
        self._last = [0.0] * self.size
        self._count = [0] * self.size
        self._prev = ()
        self._idx = self._table[0]
        self._u_n = 0.0

    @property
    def weights(self) -> np.ndarray:
        """A copy of the physical weights (size cells)."""
        return np.array(self._w)

    @property
    def counts(self) -> np.ndarray:
        """How many times each physical cell has learned since reset."""
        return np.array(self._count)

    def level(self, x: float) -> int:
        """The quantization level of input x (clipped to the input range)."""
        k = round((x - self.lo) * self._scale)
        return 0 if k < 0 else (self.levels - 1 if k >= self.levels else k)

    def addresses(self, x: float) -> tuple:
        """The physical cells input x activates (c of them; hashed ones may repeat)."""
        return self._table[self.level(x)]

    def output(self, x: float) -> float:
        """u_n = Σ w over the cells x activates; remembers them for the next `learn`."""
        idx = self._table[self.level(x)]
        w = self._w
        u_n = 0.0
        for i in idx:
            u_n += w[i]
        self._idx, self._u_n = idx, u_n
        return u_n

    def learn(self, target: float) -> None:
        """Move the cells activated by the last `output` toward making u_n equal `target`."""
        idx, w, last, count = self._idx, self._w, self._last, self._count
        if self.q is None:
            shares = self._plain_shares
        else:
            q = self.q
            credits = [(1.0 / (count[i] + 1)) ** q for i in idx]
            total = sum(credits)
            shares = [cr / total for cr in credits]
        g = self.eta * (target - self._u_n)
        alpha, beta = self.alpha, self.beta
        mean = self._u_n / self.c
        if idx is self._prev and not self.hashed:
            # the same cells as last period, none twice: each cell's update reads only its own
            # weight and last change, so one pass gives the two-pass rule's numbers exactly
            for i, sh in zip(idx, shares):
                d = g * sh + alpha * last[i] + beta * (mean - w[i])
                w[i] += d
                last[i] = 0.0 + d
                count[i] += 1
            return
        deltas = [g * sh + alpha * last[i] + beta * (mean - w[i]) for i, sh in zip(idx, shares)]
        for i in self._prev:
            last[i] = 0.0
        for i, d in zip(idx, deltas):
            w[i] += d
            last[i] += d
            count[i] += 1
        self._prev = idx
