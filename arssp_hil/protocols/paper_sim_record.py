"""paper-sim's record extension: the paper's claims, each judged at a friction scale, and how.

Schema 2 added the friction scale and the measurement to a claim (`Claim`) and `claim_analysis`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from arssp_hil.runtime.record import Measurement, RecordError, RunRecord, VariantRecord, since, when_set


@dataclass(slots=True)
class Claim:
    """One of the paper's claims (paper-sim, its three variants) judged at one friction scale: its
    measurement with the profile's limits (`holds` is whether that passed, checked on reading),
    whether a failure fails the run (`binding`), the values it compares (variant slug → value in
    `values_unit`: coupling-induced RMS pitch error, deg, or step overshoot, %) and how much
    decoupling cut CMAC-PID's coupling-induced error at that scale (`reduction_pct`)."""

    text: str
    holds: bool
    evidence: str
    friction_scale: float | None = field(default=None, metadata=since(2))
    binding: bool = field(default=False, metadata=since(2))
    measurement: Measurement | None = field(default=None, metadata=since(2))
    values: dict[str, float] = field(default_factory=dict, metadata=since(2))
    values_unit: str = field(default="", metadata=since(2))
    reduction_pct: float | None = field(default=None, metadata=since(2))

    def validate(self, where: str) -> None:
        if self.measurement is not None and self.holds != self.measurement.passed:
            raise RecordError(f"{where}holds: recorded {'true' if self.holds else 'false'}, but its measurement "
                              f"{'passed' if self.measurement.passed else 'failed'} its limits")


@dataclass(slots=True)
class ClaimAnalysis:
    """How paper-sim judged its claims: the friction scales (plant friction torques × scale; 0 is
    friction off, 1 the profile's own) and those whose failures fail the run, the pitch breakaway
    friction at scale 1 and the torque the other axes' motion puts on pitch (N·m, over the coupling
    window), and the extra runs (each variant per scale with the other axes moving and held still).
    `not_evaluated` says why there are no claims (an external backend: no simulated plant)."""

    friction_scales: list[float]
    binding_friction_scales: list[float]
    breakaway_friction_Nm: float | None = None
    coupling_torque_rms_Nm: float | None = None
    coupling_torque_peak_Nm: float | None = None
    runs: list[VariantRecord] = field(default_factory=list)
    not_evaluated: str | None = None


@dataclass(slots=True)
class PaperSimRecord(RunRecord):
    """A paper-sim run: its claims (the paper's three variants only), the coupling window its
    measurements used (s) and the claim analysis."""

    claims: list[Claim] | None = field(default=None, metadata=when_set())
    coupling_window_s: tuple[float, float] | None = field(default=None, metadata=when_set())
    claim_analysis: ClaimAnalysis | None = field(default=None, metadata=when_set())
