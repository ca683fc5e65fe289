"""A run's variants: the controller/decoupling combinations a protocol runs, and the usual plan."""

from __future__ import annotations

from dataclasses import dataclass

from arssp_hil.control.axis import CONTROLLER_NAMES
from arssp_hil.errors import UsageError


@dataclass
class Variant:
    """One controller/decoupling combination of a run."""

    controller: str
    decoupling: bool
    counts: bool = True

    @property
    def label(self) -> str:
        return f"{self.controller}, decoupling {'on' if self.decoupling else 'off'}"

    @property
    def slug(self) -> str:
        return f"{self.controller}-decoupling-{'on' if self.decoupling else 'off'}"


def check_controller(opts) -> None:
    if opts.controller is not None and opts.controller not in CONTROLLER_NAMES:
        raise UsageError(f"unknown controller {opts.controller!r}; known: {', '.join(CONTROLLER_NAMES)}")


def plan_variants(opts) -> tuple[str, list[Variant]]:
    """The usual plan: the chosen (else the profile's default) controller with decoupling on, off or
    both (`compare`: off, the baseline that does not count, then on); and the `decoupling` value the
    record states."""
    check_controller(opts)
    controller = opts.controller or opts.profile.data["controllers"]["default"]
    mode = opts.decoupling or "on"
    if mode == "compare":
        return mode, [Variant(controller, False, counts=False), Variant(controller, True)]
    return mode, [Variant(controller, mode == "on")]
