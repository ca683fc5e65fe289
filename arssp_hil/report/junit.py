"""junit.xml: one <testcase> per measurement, so CI systems show a run's results like a test suite.

classname is `<protocol>.<variant slug>` (`<protocol>.run` for a measurement of no variant), name the
measurement name; a failing measurement carries a <failure> with its value and limits. A protocol's
own testcases (`Protocol.judged_cases`: paper-sim's claims, `paper-sim.claims` named by their
measurement `<claim>@friction_<scale>`) follow: a failing one that counts carries a <failure>, one
that does not count for the verdict is <skipped> with the reason. An aborted run adds a testcase `<protocol>` / `run` with an <error>
holding the faults.

Every name and text passes through `text.visible` (line breaks of a text kept), so a control
character from a device or a record is written escaped (`\\x1b`): XML 1.0 has no way to carry most of
them, even as character references, and a CI server refuses the file.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

from arssp_hil.protocols.registry import for_record
from arssp_hil.report.answer import why_failed
from arssp_hil.report.blocks import fmt
from arssp_hil.report.record import Run
from arssp_hil.text import visible


def to_junit(run: Run) -> bytes:
    """The JUnit XML document (UTF-8 bytes with an XML declaration)."""
    protocol = run.protocol
    suites = ET.Element("testsuites")
    suite = ET.SubElement(suites, "testsuite", name=f"arssp-hil.{protocol}")
    failures = errors = skipped = 0
    claimed = run.reported_apart
    measurements = [m for m in run.measurements if m.name not in claimed]
    for m in measurements:
        case = ET.SubElement(suite, "testcase", classname=f"{protocol}.{m.variant or 'run'}",
                             name=m.name, time="0")
        if not m.passed:
            failures += 1
            ET.SubElement(case, "failure", message=_out_of_limits(m), type="OutOfLimits").text = _out_of_limits(m)
    judged = for_record(protocol).judged_cases(run.record)
    for judged_case in judged:
        m = judged_case.measurement
        case = ET.SubElement(suite, "testcase", classname=f"{protocol}.{judged_case.group}", name=m.name, time="0")
        if m.passed:
            continue
        message = f"{judged_case.what}: {_out_of_limits(m)}"
        if judged_case.counts:
            failures += 1
            ET.SubElement(case, "failure", message=message, type=judged_case.failure_type).text = judged_case.detail
        else:
            skipped += 1
            ET.SubElement(case, "skipped", message=f"{message} ({judged_case.why_not_counted})"
                          ).text = judged_case.detail
    if run.aborted:
        errors += 1
        case = ET.SubElement(suite, "testcase", classname=protocol, name="run", time="0")
        lines = [f"t={fmt(f.t_s)} s {fmt(f.variant)}: {f.kind}: {f.message}"
                 for f in run.faults] or ["the run did not finish"]
        exit_code = fmt(run.record.exit_code)
        ET.SubElement(case, "error", message=f"run aborted (exit code {exit_code}): {lines[0]}",
                      type="Aborted").text = "\n".join(lines)
    tests = len(measurements) + len(judged) + (1 if run.aborted else 0)
    for element in (suites, suite):
        element.set("tests", str(tests))
        element.set("failures", str(failures))
        element.set("errors", str(errors))
        element.set("skipped", str(skipped))
    if run.record.started:
        suite.set("timestamp", run.record.started)
    _escape(suites)
    ET.indent(suites)
    return ET.tostring(suites, encoding="utf-8", xml_declaration=True)


def _escape(root: ET.Element) -> None:
    """Every attribute and text under `root` through `visible`, a text's line breaks kept."""
    for element in root.iter():
        for key, value in element.attrib.items():
            element.set(key, visible(value))
        if element.text:
            element.text = "\n".join(visible(line) for line in element.text.split("\n"))


def _out_of_limits(m) -> str:
    return why_failed(m)
