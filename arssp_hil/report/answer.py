"""What a report leads with: each measurement's state, the verdict's one-line reason, the
measurements that decided it, and a compare run's off→on table.

A measurement's state: `PASS` or `FAIL` against its limits; `—` when it has none (reported, nothing
to judge); `did not settle` for a settling time that is not finite and `no value` for any other
measurement that is not finite (both fail the run, limits or not: a value that was never reached
cannot be within them). The report, the console summary and the campaign report say the same.
"""

from __future__ import annotations

import math

from arssp_hil.runtime.record import Measurement

NO_LIMITS = "—"
DID_NOT_SETTLE = "did not settle"
NO_VALUE = "no value"


def has_limits(m: Measurement) -> bool:
    return m.low is not None or m.high is not None


def state(m: Measurement) -> str:
    """PASS, FAIL, —, did not settle or no value (see the module docstring)."""
    if not math.isfinite(m.value):
        return DID_NOT_SETTLE if "settling_time" in m.name else NO_VALUE
    if not has_limits(m):
        return NO_LIMITS
    return "PASS" if m.passed else "FAIL"


def fmt_number(value: float | None, digits: int = 6) -> str:
    """`digits` significant digits; None and non-finite → — (the state says why)."""
    if value is None or not math.isfinite(value):
        return "—"
    return f"{value:.{digits}g}"


def limits_text(m: Measurement) -> str:
    if m.low is not None and m.high is not None:
        return f"[{fmt_number(m.low)}, {fmt_number(m.high)}]"
    if m.low is not None:
        return f"≥ {fmt_number(m.low)}"
    if m.high is not None:
        return f"≤ {fmt_number(m.high)}"
    return NO_LIMITS


def why_failed(m: Measurement) -> str:
    """`name = value unit outside limits [low, high]`, or why the value is missing."""
    s = state(m)
    if s == DID_NOT_SETTLE:
        return f"{m.name} did not settle (not within its settling band by the end of the window measured)"
    if s == NO_VALUE:
        return f"{m.name} has no value (not measured or not finite)"
    return f"{m.name} = {f'{fmt_number(m.value)} {m.unit}'.strip()} outside limits {limits_text(m)}"


def deciding(measurements: list[Measurement]) -> list[Measurement]:
    """The measurements that decided the verdict: the failing ones first, then those with limits."""
    failing = [m for m in measurements if not m.passed]
    return failing + [m for m in measurements if m.passed and has_limits(m)]


def reason(verdict: str, counted: list[Measurement], first_fault: str | None, variant_label=None) -> str:
    """One line: why the run got its verdict."""
    if verdict == "ABORTED":
        return f"stopped before it finished: {first_fault}" if first_fault else "stopped before it finished"
    failing = [m for m in counted if not m.passed]
    judged = sum(1 for m in counted if has_limits(m))
    if failing:
        where = (lambda m: f" ({variant_label(m)})" if variant_label and variant_label(m) else "")
        more = f" and {len(failing) - 1} more" if len(failing) > 1 else ""
        return f"{why_failed(failing[0])}{where(failing[0])}{more}; {len(failing)} of {len(counted)} failed"
    if verdict == "FAIL":
        return f"the run ended with a failure: {first_fault}" if first_fault else "the run did not pass"
    if not judged:
        return f"no measurement has limits; {len(counted)} reported"
    unjudged = len(counted) - judged
    return f"{judged} of {judged} measurements with limits within them" + (
        f"; {unjudged} reported without limits" if unjudged else "")


def change_text(off: float, on: float) -> str:
    """on − off, and as a percentage of off where that means something."""
    if not (math.isfinite(off) and math.isfinite(on)):
        return "—"
    text = f"{on - off:+.3g}"
    if off != 0:
        pct = 100 * (on - off) / abs(off)
        text += f" ({pct:+.0f} %)" if abs(pct) >= 1 else f" ({pct:+.1g} %)"
    return text


def compare_rows(off: list[Measurement], on: list[Measurement], digits: int = 6) -> list[list[str]]:
    """measurement, off, on, unit, change, limits, verdict (of the counted `on`), values to `digits`
    significant digits: failing first, then those with limits, then the rest, each in the order
    measured."""
    by_name = {m.name: m for m in off}
    ordered = deciding(on) + [m for m in on if m.passed and not has_limits(m)]
    rows = []
    for m in ordered:
        before = by_name.get(m.name)
        rows.append([m.name, fmt_number(before.value, digits) if before else "—", fmt_number(m.value, digits), m.unit,
                     change_text(before.value, m.value) if before else "—", limits_text(m), state(m)])
    return rows


COMPARE_HEADER = ["measurement", "off", "on", "unit", "change", "limits", "verdict"]
