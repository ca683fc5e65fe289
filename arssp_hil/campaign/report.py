"""A campaign's report (`DIR/report.md`, `DIR/report.html`, `DIR/plots/`) from its summary alone.

Pass rate and spread per measurement and variant; a histogram per measurement with the variants
(e.g. decoupling off and on) side by side; the worst runs by the main measurement (`--metric`,
default the protocol's first declared measurement; larger is worse: every declared measurement is an
error, a time or an overshoot) with their parameters and links to their own reports; a scatter of
each varied parameter against the main measurement.
"""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from arssp_hil.errors import UsageError  # noqa: E402
from arssp_hil.protocols import catalog  # noqa: E402
from arssp_hil.report.document import Document, Image, Paragraph, Section, Table, fmt  # noqa: E402
from arssp_hil.report.html_page import to_html  # noqa: E402
from arssp_hil.report.markdown import to_markdown  # noqa: E402

WORST_RUNS = 5


def metric_name(protocol: str, metric: str | None) -> str:
    """`--metric`, checked against what the protocol declares; default its first declared measurement."""
    if metric is None:
        pattern = catalog.MEASUREMENTS[protocol][0][0]
        return pattern.replace("{axis}", catalog.AXES_MEASURED[0])
    if not catalog.declared(protocol, metric):
        raise UsageError(f"--metric {metric}: {protocol} measures no such quantity; it measures "
                         f"{catalog.names(protocol)}")
    return metric


def _values(summary: dict) -> dict[tuple[str, str], list[tuple[int, float, bool]]]:
    """(measurement, variant label) -> [(run index, value, passed)] over the runs."""
    out: dict[tuple[str, str], list] = {}
    for run in summary["runs"]:
        for variant in run["variants"]:
            for m in variant["measurements"]:
                if m.get("value") is not None:
                    out.setdefault((m["name"], variant["label"]), []).append(
                        (run["index"], float(m["value"]), bool(m.get("passed"))))
    return out


def render_campaign(out: Path, summary: dict, metric: str) -> None:
    values = _values(summary)
    plots = out / "plots"
    plots.mkdir(exist_ok=True)
    images = [_histogram(plots, name, {label: v for (n, label), v in values.items() if n == name})
              for name in sorted({n for n, _ in values})]
    images += _scatters(plots, summary, values, metric)
    c = summary["campaign"]
    facts = [["protocol", c["protocol"]], ["profile", c["profile"]], ["seed", str(c["seed"])],
             ["varied", "; ".join(c["vary"]) or "—"], ["runs", f"{summary['completed']} of {summary['total']} "
                                                        f"completed, {summary['passed']} passed"]]
    rows = [[name, label, str(len(v)), f"{100 * sum(p for *_, p in v) / len(v):.1f} %",
             fmt(float(np.mean([x for _, x, _ in v]))), fmt(min(x for _, x, _ in v)), fmt(max(x for _, x, _ in v))]
            for (name, label), v in sorted(values.items())]
    sections = [Section("Campaign", [Table(["field", "value"], facts)]),
                Section("Pass rate per measurement", [Table(
                    ["measurement", "variant", "runs", "pass rate", "mean", "min", "max"], rows)
                    if rows else Paragraph("No measurements recorded.")]),
                _worst(summary, metric),
                Section("Figures", [Image(title, rel) for title, rel in images])]
    if summary["remaining"]:
        verdict = "ABORTED"
    else:
        verdict = "PASS" if summary["passed"] == summary["total"] else "FAIL"
    banner = (f"INCOMPLETE: {summary['remaining']} of {summary['total']} runs remain; rerun the same "
              "command to finish them." if summary["remaining"] else None)
    doc = Document(f"arssp-hil sweep {c['protocol']} — {out.name}", verdict, "", banner, sections)
    (out / "report.md").write_text(to_markdown(doc))
    (out / "report.html").write_text(to_html(doc, out))


def _worst(summary: dict, metric: str) -> Section:
    scored = []
    for run in summary["runs"]:
        vals = [m["value"] for v in run["variants"] for m in v["measurements"]
                if m["name"] == metric and m.get("value") is not None]
        scored.append((max(vals) if vals else math.inf, run))  # no value (tripped, crashed) is worst
    scored.sort(key=lambda pair: (-pair[0], pair[1]["index"]))
    rows = [[str(run["index"]), fmt(value) if math.isfinite(value) else "—", str(run["exit_code"]),
             ", ".join(f"{k}={fmt(v)}" for k, v in run["params"].items()) or "—",
             f"{run['run_dir']}/report.html", run.get("message") or ""]
            for value, run in scored[:WORST_RUNS]]
    return Section(f"Worst runs by {metric}", [Table(["run", metric, "exit", "parameters", "report", "message"], rows)
                                               if rows else Paragraph("No runs completed.")])


def _histogram(plots: Path, name: str, by_variant: dict) -> tuple[str, str]:
    labels = sorted(by_variant)
    fig, axes = plt.subplots(1, len(labels), figsize=(4 * len(labels), 3), sharex=True, squeeze=False)
    for ax, label in zip(axes[0], labels):
        ax.hist([x for _, x, _ in by_variant[label]], bins=20)
        ax.set_title(label, fontsize=9)
        ax.set_xlabel(name, fontsize=8)
    axes[0][0].set_ylabel("runs")
    fig.tight_layout()
    rel = f"plots/hist_{name}.png"
    fig.savefig(plots.parent / rel, dpi=80)
    plt.close(fig)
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
            xs = [_scalar(by_index[i][param]) for i, _, _ in v if param in by_index[i]]
            ys = [x for i, x, _ in v if param in by_index[i]]
            ax.scatter(xs, ys, s=12, label=label)
        ax.set_xlabel(param, fontsize=8)
        ax.set_ylabel(metric, fontsize=8)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7)
        fig.tight_layout()
        rel = f"plots/scatter_{param.replace('.', '_')}.png"
        fig.savefig(plots.parent / rel, dpi=80)
        plt.close(fig)
        out.append((f"{metric} against {param}", rel))
    return out


def _scalar(value) -> float:
    return float(value[0]) if isinstance(value, list) else float(value)
