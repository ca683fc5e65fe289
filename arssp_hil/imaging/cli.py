"""`arssp-hil sharpness`: edge strength of photographs, or of a sharp image blurred by a run's motion.

    sharpness IMAGE... [--before PATH|GLOB... --after PATH|GLOB...]
    sharpness --from-run RUN_DIR --image IMAGE [--exposure-s S] [--at-s S]

Both print a table (or JSON with `--json`) and write a bar plot (`--plot PATH`; default
`./sharpness.png`, or `RUN_DIR/sharpness.png` with `--from-run`; `--no-plot` writes none; with `--json`
and no `--from-run` only `--plot` writes one: a script reading JSON leaves no file in the working
directory it did not ask for).
Edge strengths are normalized by the largest one of the set. With `--from-run` the exposure window of
each variant starts at `--at-s` or, by default, where that variant's image motion is largest (the
worst photograph the run could take). See docs/sharpness.md.
"""

from __future__ import annotations

import argparse
import glob
import json
import re
import sys
from pathlib import Path

from rich.console import Console
from rich.table import Table

from arssp_hil.errors import UsageError
from arssp_hil.imaging import motion_blur
from arssp_hil.imaging.run_trace import load_traces
from arssp_hil.imaging.settings import ImagingSettings
from arssp_hil.imaging.sharpness import edge_strength, normalize_max
from arssp_hil.profile import load_profile

GLOB_CHARS = re.compile(r"[*?\[]")


def register_cli(subparsers) -> argparse.ArgumentParser:
    """Add the `sharpness` subcommand to an argparse subparsers object; its handler is `func`."""
    p = subparsers.add_parser("sharpness", help="edge strength of images (paper Figure 18)",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("images", nargs="*", metavar="IMAGE", help="image files (PNG, JPEG, TIFF, 8/16-bit)")
    p.add_argument("--before", nargs="+", default=[], metavar="PATH|GLOB", help="images before the change")
    p.add_argument("--after", nargs="+", default=[], metavar="PATH|GLOB", help="images after the change")
    p.add_argument("--from-run", metavar="RUN_DIR", help="blur --image by each variant's recorded boresight motion")
    p.add_argument("--image", metavar="IMAGE", help="the sharp image to blur (with --from-run)")
    p.add_argument("--exposure-s", type=float, help="exposure time (default: profile imaging.exposure_s, 0.02)")
    p.add_argument("--at-s", type=float, help="exposure start in run time (default: each variant's worst window)")
    p.add_argument("--focal-length-m", type=float, help="camera focal length (default: profile, 0.1)")
    p.add_argument("--pixel-pitch-m", type=float, help="sensor pixel pitch (default: profile, 5.5e-6)")
    p.add_argument("--threshold", type=float, help="edge threshold T on the Sobel magnitude, luminance/pixel "
                   "(default: profile imaging.edge_threshold, else Otsu per image)")
    p.add_argument("--save-blurred", metavar="DIR", help="write each variant's blurred image there (with --from-run)")
    p.add_argument("--plot", metavar="PATH", help="bar plot PNG (default ./sharpness.png, none with --json; RUN_DIR/sharpness.png with --from-run)")
    p.add_argument("--no-plot", action="store_true", help="write no plot")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p.set_defaults(func=cmd_sharpness)
    return p


def cmd_sharpness(args) -> int:
    """Handler of `arssp-hil sharpness`; raises UsageError for bad input; returns the exit code 0."""
    settings = _settings(args)
    if args.from_run:
        result = _from_run(args, settings)
    else:
        result = _measure_images(args, settings)
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        _print_table(result)
    return 0


def _settings(args) -> ImagingSettings:
    for name in ("exposure_s", "focal_length_m", "pixel_pitch_m", "threshold"):
        value = getattr(args, name)
        if value is not None and not value > 0:
            raise UsageError(f"--{name.replace('_', '-')}: must be a number > 0, got {value}")
    profile = load_profile(getattr(args, "profile", None))
    return ImagingSettings.from_profile_data(profile.data).with_overrides(
        exposure_s=args.exposure_s, focal_length_m=args.focal_length_m,
        pixel_pitch_m=args.pixel_pitch_m, edge_threshold=args.threshold)


def _plot_path(args, default: Path | None) -> Path | None:
    if args.no_plot:
        return None
    return Path(args.plot) if args.plot else default


def _expand(items, option) -> list[str]:
    paths = []
    for item in items:
        if GLOB_CHARS.search(item) and not Path(item).exists():
            matches = sorted(glob.glob(item))
            if not matches:
                raise UsageError(f"{option} {item!r}: no file matches")
            paths.extend(matches)
        else:
            paths.append(item)
    return paths


def _measure_images(args, settings: ImagingSettings) -> dict:
    only_with_run = {"--image": args.image, "--at-s": args.at_s, "--exposure-s": args.exposure_s,
                     "--focal-length-m": args.focal_length_m, "--pixel-pitch-m": args.pixel_pitch_m,
                     "--save-blurred": args.save_blurred}
    for option, value in only_with_run.items():
        if value is not None:
            raise UsageError(f"{option}: only with --from-run")
    sets = {"images": _expand(args.images, "IMAGE"), "before": _expand(args.before, "--before"),
            "after": _expand(args.after, "--after")}
    if not any(sets.values()):
        raise UsageError("sharpness: give IMAGE files, --before/--after images, or --from-run RUN_DIR")
    rows = []
    for set_name, paths in sets.items():
        for path in paths:
            e = edge_strength(_luminance(path), settings.edge_threshold)
            rows.append({"name": path, "set": set_name, "edge_strength": e.value, "threshold": e.threshold,
                         "edge_fraction": e.edge_fraction})
    for row, norm in zip(rows, normalize_max([r["edge_strength"] for r in rows])):
        row["normalized"] = float(norm)
    plot = _plot_path(args, None if args.json else Path("sharpness.png"))
    if plot is not None:
        groups = {s: [r["normalized"] for r in rows if r["set"] == s] for s in sets if sets[s]}
        labels = [Path(p).name for p in sets["images"]] if list(groups) == ["images"] else None
        from arssp_hil.imaging.plot import bar_plot  # matplotlib: imported only when a plot is drawn

        bar_plot(groups, plot, xlabels=labels, title="Edge strength")
    return {"threshold": _threshold_source(settings), "images": rows,
            "plot": str(plot) if plot is not None else None}


def _luminance(path):
    from arssp_hil.imaging.io import load_luminance  # Pillow: imported only when an image is read

    lum = load_luminance(path)
    if min(lum.shape) < 3:
        raise UsageError(f"{path}: too small for a gradient (need at least 3x3 pixels, got {lum.shape})")
    return lum


def _from_run(args, settings: ImagingSettings) -> dict:
    if args.images or args.before or args.after:
        raise UsageError("--from-run: takes no IMAGE/--before/--after; give the sharp image with --image")
    if not args.image:
        raise UsageError("--from-run: needs --image IMAGE (the sharp image to blur)")
    sharp = _luminance(args.image)
    traces = load_traces(args.from_run)
    reference = edge_strength(sharp, settings.edge_threshold)
    rows = []
    for trace in traces:
        dx, dy = motion_blur.displacement_px(trace.x_rad, trace.y_rad, settings.focal_length_m,
                                             settings.pixel_pitch_m)
        start_s = _window_start(args.at_s, trace, dx, dy, settings.exposure_s)
        psf = motion_blur.psf_from_trajectory(trace.t_s, dx, dy, start_s, settings.exposure_s)
        blurred = motion_blur.convolve(sharp, psf)
        e = edge_strength(blurred, settings.edge_threshold)
        row = {"label": trace.label, "controller": trace.controller, "decoupling": trace.decoupling,
               "start_s": start_s, "blur_rms_px": psf.rms_px, "blur_extent_px": psf.extent_px,
               "edge_strength": e.value, "threshold": e.threshold}
        if args.save_blurred:
            from arssp_hil.imaging.io import save_luminance_png

            row["blurred_image"] = str(save_luminance_png(
                blurred, Path(args.save_blurred) / f"{re.sub(r'[^A-Za-z0-9._-]+', '_', trace.label)}.png"))
        rows.append(row)
    norms = normalize_max([reference.value] + [r["edge_strength"] for r in rows])
    for row, norm in zip(rows, norms[1:]):
        row["normalized"] = float(norm)
    plot = _plot_path(args, Path(args.from_run) / "sharpness.png")
    if plot is not None:
        from arssp_hil.imaging.plot import bar_plot

        bar_plot({"edge strength": list(norms)}, plot, xlabels=["sharp"] + [r["label"] for r in rows],
                 title=f"Edge strength, {settings.exposure_s * 1e3:g} ms exposure")
    return {"image": args.image, "run_dir": args.from_run, "exposure_s": settings.exposure_s,
            "focal_length_m": settings.focal_length_m, "pixel_pitch_m": settings.pixel_pitch_m,
            "threshold": _threshold_source(settings),
            "reference": {"edge_strength": reference.value, "threshold": reference.threshold,
                          "normalized": float(norms[0])},
            "variants": rows, "plot": str(plot) if plot is not None else None}


def _window_start(at_s, trace, dx, dy, exposure_s) -> float:
    t0, t1 = float(trace.t_s[0]), float(trace.t_s[-1])
    if exposure_s > t1 - t0 + motion_blur.TIME_TOL_S:
        raise UsageError(f"--exposure-s {exposure_s:g}: longer than the record of variant "
                         f"{trace.label!r} ({t1 - t0:g} s)")
    if at_s is None:
        starts, spread = motion_blur.window_spread_px(trace.t_s, dx, dy, exposure_s)
        return float(starts[int(spread.argmax())])
    if not t0 <= at_s <= t1 - exposure_s + motion_blur.TIME_TOL_S:
        raise UsageError(f"--at-s {at_s:g}: the exposure must lie within variant {trace.label!r}'s "
                         f"record, start in [{t0:g}, {t1 - exposure_s:g}] s")
    return float(at_s)


def _threshold_source(settings: ImagingSettings) -> str | float:
    return "otsu" if settings.edge_threshold is None else settings.edge_threshold


def _print_table(result: dict) -> None:
    console = Console()
    if "variants" in result:
        table = Table(title=f"Edge strength of {result['image']} after a "
                            f"{result['exposure_s'] * 1e3:g} ms exposure")
        for col in ("variant", "controller", "decoupling", "start s", "blur RMS px", "blur extent px",
                    "edge strength", "normalized"):
            table.add_column(col, justify="left" if col in ("variant", "controller") else "right")
        ref = result["reference"]
        table.add_row("sharp", "", "", "", "0", "0", f"{ref['edge_strength']:.4f}",
                      f"{ref['normalized']:.3f}")
        for r in result["variants"]:
            table.add_row(r["label"], r["controller"], _on_off(r["decoupling"]), f"{r['start_s']:.3f}",
                          f"{r['blur_rms_px']:.2f}", f"{r['blur_extent_px']:.2f}",
                          f"{r['edge_strength']:.4f}", f"{r['normalized']:.3f}")
    else:
        table = Table(title="Edge strength (mean Sobel magnitude at edge points, luminance/pixel)")
        for col in ("image", "set", "threshold", "edge points %", "edge strength", "normalized"):
            table.add_column(col, justify="left" if col in ("image", "set") else "right")
        for r in result["images"]:
            table.add_row(r["name"], r["set"], f"{r['threshold']:.4f}", f"{100 * r['edge_fraction']:.1f}",
                          f"{r['edge_strength']:.4f}", f"{r['normalized']:.3f}")
    if not console.is_terminal:   # a file or a pipe: never wrap a row
        needed = console.measure(table, options=console.options.update_width(10_000)).maximum
        console = Console(width=max(console.width, needed))
    console.print(table)
    if result["plot"]:
        console.print(f"plot: {result['plot']}")


def _on_off(decoupling) -> str:
    return {True: "on", False: "off"}.get(decoupling, "" if decoupling is None else str(decoupling))


def main(argv=None) -> int:
    """Run `sharpness` alone: `python -m arssp_hil.imaging.cli [--profile NAME] sharpness ...`."""
    parser = argparse.ArgumentParser(prog="arssp-hil")
    parser.add_argument("--profile", help="bench profile name or path (default sim)")
    register_cli(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except UsageError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
