"""A campaign's report (`DIR/report.md`, `DIR/report.html`, `DIR/plots/`) from its summary alone.

The verdict with its reason first; then each failed run with what failed (measurement, value,
limits, or the fault), its parameters and a link to its report; the pass rate per variant (runs in
which every measurement of it passed); the main measurement's histogram and its scatter against the
first varied parameter, side by side; the pass rate per measurement (a value that is not finite
counts as a failure; those with failures first), with the spread of the finite values; the worst
runs, failed ones first, then by the main measurement (`--metric`, default the protocol's first
declared measurement; larger is worse, but for an attenuation: `Protocol.is_higher_better`); the
other figures: a histogram per measurement with the variants side by side (whole-number counts)
and a scatter of each varied parameter against the main measurement.
"""

from __future__ import annotations

import io
import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.ticker import MaxNLocator  # noqa: E402

from arssp_hil.errors import UsageError  # noqa: E402
from arssp_hil.protocols.registry import protocol as registered_protocol  # noqa: E402

from arssp_hil.report.blocks import Document, Figures, Image, Paragraph, Section, Table, fmt  # noqa: E402
from arssp_hil.report.html_page import to_html  # noqa: E402
from arssp_hil.report.markdown import to_markdown  # noqa: E402
from arssp_hil.safe_files import make_dirs, replace_bytes, replace_text  # noqa: E402

WORST_RUNS = 5


def metric_name(protocol: str, metric: str | None) -> str:
    """`--metric`, checked against what the protocol declares; default its first declared measurement."""
    if metric is None:
        return registered_protocol(protocol).first_measurement()
    if not registered_protocol(protocol).declares(metric):
        raise UsageError(f"--metric {metric}: {protocol} measures no such quantity; it measures "
                         f"{registered_protocol(protocol).measurement_names()}")
    return metric


RUN_WIDE = "run-wide"  # the variant label of a run's measurements of no variant (paper-sim's claims)


def _variants(run: dict) -> list[tuple[str, list[dict]]]:
    """(variant label, measurements) of one run's summary entry, its run-wide measurements last."""
    out = [(v["label"], v["measurements"]) for v in run["variants"]]
    if run.get("run_measurements"):
        out.append((RUN_WIDE, run["run_measurements"]))
    return out


def _values(summary: dict) -> dict[tuple[str, str], list[tuple[int, float | None, bool]]]:
    """(measurement, variant label) -> [(run index, value or None when not finite, passed)]."""
    out: dict[tuple[str, str], list] = {}
    for run in summary["runs"]:
        for label, measurements in _variants(run):
            for m in measurements:
                value = None if m.get("value") is None else float(m["value"])
                out.setdefault((m["name"], label), []).append((run["index"], value, bool(m.get("passed"))))
    return out


def _rate(passed: int, total: int) -> str:
    return f"{100 * passed / total:.1f} % ({passed} of {total})" if total else "—"


def render_campaign(out: Path, summary: dict, metric: str) -> None:
    values = _values(summary)
    plots = out / "plots"
    make_dirs(plots)
    images = [_histogram(plots, name, {label: v for (n, label), v in values.items() if n == name},
                         _limit_values(summary, name))
              for name in sorted({n for n, _ in values})]
    images = [i for i in images if i is not None] + _scatters(plots, summary, values, metric)
    lead = _lead_images(images, metric)
    c = summary["campaign"]
    failed_runs = [r for r in summary["runs"] if r["exit_code"] != 0]
    facts = [["protocol", c["protocol"]], ["profile", c["profile"]], ["seed", str(c["seed"])],
             ["varied", "; ".join(c["vary"]) or "—"], ["runs", f"{summary['completed']} of {summary['total']} "
                                                        f"completed, {summary['passed']} passed"]]
    sections = [_failed(failed_runs), _per_variant(summary)]
    if lead:
        sections.append(Section(f"{metric} over the runs",
                                [Figures([Image(title, rel) for title, rel in lead])]))
    sections += [Section("Pass rate per measurement", [_per_measurement(values, _limited(summary))]),
                 _worst(summary, metric),
                 Section("Campaign", [Table(["field", "value"], facts)]),
                 Section("Figures", [Image(title, rel) for title, rel in images if (title, rel) not in lead])]
    if summary["remaining"]:
        verdict = "ABORTED"
    else:
        verdict = "PASS" if summary["passed"] == summary["total"] else "FAIL"
    banner = (f"INCOMPLETE: {summary['remaining']} of {summary['total']} runs remain; rerun the same "
              "command to finish them." if summary["remaining"] else None)
    doc = Document(f"arssp-hil sweep {c['protocol']} — {out.name}", verdict, _reason(summary, failed_runs),
                   banner, sections)
    replace_text(out / "report.md", to_markdown(doc))
    replace_text(out / "report.html", to_html(doc, out))


def _lead_images(images: list[tuple[str, str]], metric: str) -> list[tuple[str, str]]:
    """The figures the report leads with: the main measurement's histogram and its scatter against
    the first varied parameter."""
    hist = [i for i in images if i[1] == f"plots/hist_{metric}.png"]
    scatter = [i for i in images if i[1].startswith("plots/scatter_")]
    return hist + scatter[:1]


def _reason(summary: dict, failed_runs: list[dict]) -> str:
    done = f"{summary['passed']} of {summary['completed']} completed runs passed"
    if not failed_runs:
        return done
    first = failed_runs[0]
    return f"{done}; run {first['index']}: {first.get('message') or 'exit ' + str(first['exit_code'])}"


def _failed(failed_runs: list[dict]) -> Section:
    """Each failed run: what failed (measurement, value, limits, or the fault), its parameters, its report."""
    rows = []
    for run in failed_runs:
        failed = run.get("failed") or []
        what = "; ".join(f"{f['why']}" + (f" ({f['variant']})" if f.get("variant") else "") for f in failed)
        rows.append([str(run["index"]), str(run["exit_code"]), what or (run.get("message") or "—"),
                     _params(run), f"{run['run_dir']}/report.html"])
    if not rows:
        return Section("Failed runs", [Paragraph("No failed runs: every completed run passed.")])
    return Section("Failed runs", [Table(["run", "exit", "what failed", "parameters", "report"], rows)])


def _per_variant(summary: dict) -> Section:
    """Per variant: the runs in which every measurement of it passed; and every run's exit code."""
    tally: dict[str, list[int]] = {}
    for run in summary["runs"]:
        for label, measurements in _variants(run):
            t = tally.setdefault(label, [0, 0])
            t[0] += all(m.get("passed") for m in measurements)
            t[1] += 1
    rows = [[label, _rate(p, n)] for label, (p, n) in tally.items()]
    rows.append(["whole run (exit code 0)", _rate(summary["passed"], summary["completed"])])
    return Section("Pass rate per variant", [Table(["variant", "runs passing"], rows)])


def _per_measurement(values: dict, limited: set[str]) -> Table | Paragraph:
    """Per measurement and variant: the pass rate (— for one without limits that always had a value),
    the runs without a value, and the finite values' mean, min and max."""
    rows = []
    for (name, label), v in sorted(values.items(), key=lambda item: (all(p for *_, p in item[1]), item[0])):
        finite = [x for _, x, _ in v if x is not None and math.isfinite(x)]
        passed = sum(p for *_, p in v)
        rate = _rate(passed, len(v)) if name in limited or passed < len(v) else "— (no limits)"
        rows.append([name, label, rate,
                     str(len(v) - len(finite)) if len(finite) < len(v) else "0",
                     fmt(float(np.mean(finite))) if finite else "—", fmt(min(finite)) if finite else "—",
                     fmt(max(finite)) if finite else "—"])
    if not rows:
        return Paragraph("No measurements recorded.")
    return Table(["measurement", "variant", "pass rate", "no value", "mean", "min", "max"], rows)


def _limited(summary: dict) -> set[str]:
    """The measurements that had limits in some run."""
    return {m["name"] for run in summary["runs"] for _, ms in _variants(run) for m in ms
            if m.get("low") is not None or m.get("high") is not None}


def _params(run: dict) -> str:
    return ", ".join(f"{k}={fmt(v)}" for k, v in run["params"].items()) or "—"


def _worst(summary: dict, metric: str) -> Section:
    """The failed runs first, then the worst `metric` (the highest; the lowest where higher is better);
    a run without its value ranks as the worst."""
    sign = -1.0 if registered_protocol(summary["campaign"]["protocol"]).is_higher_better(metric) else 1.0
    scored = []
    for run in summary["runs"]:
        vals = [m["value"] for _, ms in _variants(run) for m in ms if m["name"] == metric]
        finite = [v for v in vals if v is not None and math.isfinite(v)]
        badness = max(sign * v for v in finite) if finite and len(finite) == len(vals) else math.inf
        value = sign * badness if math.isfinite(badness) else math.nan
        scored.append((run["exit_code"] == 0, -badness, run["index"], value, run))
    scored.sort(key=lambda t: t[:3])
    rows = [[str(run["index"]), fmt(value) if math.isfinite(value) else "—", str(run["exit_code"]),
             _params(run), f"{run['run_dir']}/report.html", run.get("message") or ""]
            for *_, value, run in scored[:WORST_RUNS]]
    return Section(f"Worst runs by {metric} (failed runs first)",
                   [Table(["run", metric, "exit", "parameters", "report", "message"], rows)
                    if rows else Paragraph("No runs completed.")])


def _limit_values(summary: dict, name: str) -> list[float]:
    """The limits `name` had in any run (low and high)."""
    return sorted({m[key] for run in summary["runs"] for _, ms in _variants(run) for m in ms
                   if m["name"] == name for key in ("low", "high") if m.get(key) is not None})


NEAR_SPANS = 1.0  # a limit within this many spans of the values is drawn on the histogram


def _histogram(plots: Path, name: str, by_variant: dict, limits: list[float]) -> tuple[str, str] | None:
    """The variants' finite values side by side: whole-number counts, at most 5 value ticks; each limit
    near the values a dashed red line (one far off would squash the bars)."""
    labels = [label for label in sorted(by_variant) if any(x is not None for _, x, _ in by_variant[label])]
    if not labels:
        return None
    fig, axes = plt.subplots(1, len(labels), figsize=(min(4 * len(labels), 12), 3.2), sharex=True,
                             squeeze=False)
    finite = [x for label in labels for _, x, _ in by_variant[label] if x is not None and math.isfinite(x)]
    span = ((max(finite) - min(finite)) or abs(finite[0]) or 1.0) if finite else 0.0
    near = [v for v in limits if finite and min(finite) - NEAR_SPANS * span <= v <= max(finite) + NEAR_SPANS * span]
    for ax, label in zip(axes[0], labels):
        ax.hist([x for _, x, _ in by_variant[label] if x is not None and math.isfinite(x)],
                bins=min(20, max(5, len(by_variant[label]))))  # NaN, None: no bin
        for limit in near:
            ax.axvline(limit, color="#c62828", ls="--", lw=1, label=f"limit {limit:g}")
        if near:
            ax.legend(fontsize=7)
        ax.set_title(label, fontsize=9)
        ax.set_xlabel(name, fontsize=8)
        ax.yaxis.set_major_locator(MaxNLocator(integer=True))
        ax.xaxis.set_major_locator(MaxNLocator(nbins=5))
        ax.tick_params(axis="x", labelsize=7, labelrotation=30)
    axes[0][0].set_ylabel("runs")
    fig.tight_layout()
    rel = f"plots/hist_{name}.png"
    _save(fig, plots.parent / rel)
    return f"{name} over the runs", rel


def _scatters(plots: Path, summary: dict, values: dict, metric: str) -> list[tuple[str, str]]:
    """One scatter per varied parameter: its value (a list: its first element) against the metric."""
    by_index = {run["index"]: run["params"] for run in summary["runs"]}
    names = sorted({k for params in by_index.values() for k in params})
    out = []
    for param in names:
        fig, ax = plt.subplots(figsize=(5, 3.2))
        for (name, label), v in sorted(values.items()):
            if name != metric:
                continue
            xs = [_scalar(by_index[i][param]) for i, x, _ in v if param in by_index[i] and x is not None]
            ys = [x for i, x, _ in v if param in by_index[i] and x is not None]
            ax.scatter(xs, ys, s=12, label=label)
        ax.set_xlabel(param, fontsize=8)
        ax.set_ylabel(metric, fontsize=8)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7)
        fig.tight_layout()
        rel = f"plots/scatter_{param.replace('.', '_')}.png"
        _save(fig, plots.parent / rel)
        out.append((f"{metric} against {param}", rel))
    return out


def _save(fig, path: Path) -> None:
    """The figure as a PNG at `path`, written through a fresh file (never through a planted link)."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=80)
    plt.close(fig)
    replace_bytes(path, buf.getvalue())


def _scalar(value) -> float:
    return float(value[0]) if isinstance(value, list) else float(value)
