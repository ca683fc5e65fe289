"""The `sharpness` subcommand through its handler: images, sets, errors, and blur from a run dir."""

import argparse
import json

import numpy as np
import pytest
from PIL import Image

from arssp_hil.errors import UsageError
from arssp_hil.imaging.cli import main, register_cli
from arssp_hil.imaging.motion_blur import Psf, convolve


def disc_image(size=128, n=30, seed=5):
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:size, 0:size]
    img = np.full((size, size), 0.5)
    for _ in range(n):
        cx, cy, r = rng.uniform(0, size, 2).tolist() + [rng.uniform(5, 30)]
        img[(xx - cx) ** 2 + (yy - cy) ** 2 < r * r] = rng.random()
    return img


def box_blur(img, width_px):
    return convolve(img, Psf(np.full((width_px, width_px), 1.0 / width_px**2), (width_px // 2,) * 2))


def save8(img, path):
    Image.fromarray(np.round(img * 255).astype(np.uint8)).save(path)
    return str(path)


def parse(argv):
    parser = argparse.ArgumentParser()
    parser.add_argument("--profile")
    register_cli(parser.add_subparsers(dest="command", required=True))
    return parser.parse_args(argv)


def run_json(argv, capsys):
    assert main(argv + ["--json"]) == 0
    return json.loads(capsys.readouterr().out)


def test_images_are_measured_normalized_and_plotted(tmp_path, capsys):
    img = disc_image()
    paths = [save8(box_blur(img, w) if w > 1 else img, tmp_path / f"w{w}.png") for w in (1, 3, 5)]
    plot = tmp_path / "bars.png"
    out = run_json(["sharpness", *paths, "--plot", str(plot)], capsys)
    names = [r["name"] for r in out["images"]]
    strengths = np.array([r["edge_strength"] for r in out["images"]])
    assert names == paths
    assert np.all(np.diff(strengths) < 0)
    np.testing.assert_allclose([r["normalized"] for r in out["images"]], strengths / strengths.max())
    assert out["threshold"] == "otsu" and out["plot"] == str(plot)
    with Image.open(plot) as im:
        assert im.format == "PNG"


def test_table_lists_every_file(tmp_path, capsys):
    paths = [save8(disc_image(seed=s), tmp_path / f"img{s}.png") for s in (1, 2)]
    assert main(["sharpness", *paths, "--no-plot"]) == 0
    text = capsys.readouterr().out
    assert "img1.png" in text and "img2.png" in text and "plot:" not in text


def test_before_and_after_sets_from_globs(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "before").mkdir()
    (tmp_path / "after").mkdir()
    for i in range(3):
        save8(box_blur(disc_image(seed=i), 4), tmp_path / "before" / f"{i}.png")
        save8(disc_image(seed=i), tmp_path / "after" / f"{i}.png")
    out = run_json(["sharpness", "--before", "before/*.png", "--after", "after/*.png"], capsys)
    sets = [(r["set"], r["name"]) for r in out["images"]]
    assert sets == [("before", f"before/{i}.png") for i in range(3)] + [("after", f"after/{i}.png") for i in range(3)]
    before = [r["edge_strength"] for r in out["images"][:3]]
    after = [r["edge_strength"] for r in out["images"][3:]]
    assert all(a > b for a, b in zip(after, before))
    assert max(r["normalized"] for r in out["images"]) == 1.0
    assert not (tmp_path / "sharpness.png").exists()  # JSON for a script: no file it did not ask for
    assert main(["sharpness", "--before", "before/*.png", "--after", "after/*.png"]) == 0
    assert (tmp_path / "sharpness.png").is_file()  # the table's default plot, in the working directory


def test_16_bit_8_bit_and_colour_files_agree(tmp_path, capsys):
    img = disc_image()
    p8 = save8(img, tmp_path / "a.png")
    p16 = tmp_path / "a16.png"
    Image.fromarray(np.round(img * 65535).astype(np.uint16)).save(p16)
    ptif = tmp_path / "a16.tif"
    Image.fromarray(np.round(img * 65535).astype(np.uint16)).save(ptif)
    prgb = tmp_path / "a.jpg"
    Image.fromarray(np.round(np.stack([img] * 3, axis=-1) * 255).astype(np.uint8)).save(prgb, quality=98)
    out = run_json(["sharpness", p8, str(p16), str(ptif), str(prgb), "--no-plot"], capsys)
    values = [r["edge_strength"] for r in out["images"]]
    np.testing.assert_allclose(values[1:3], values[0], rtol=5e-3)
    assert values[3] == pytest.approx(values[0], rel=0.05)


def test_unreadable_and_missing_files_are_named(tmp_path, capsys):
    bad = tmp_path / "broken.png"
    bad.write_bytes(b"not a picture at all")
    with pytest.raises(UsageError, match="broken.png"):
        main_args = parse(["sharpness", str(bad), "--no-plot"])
        main_args.func(main_args)
    assert main(["sharpness", str(tmp_path / "missing.jpg"), "--no-plot"]) == 2
    err = capsys.readouterr().err
    assert "missing.jpg" in err and "Traceback" not in err


def test_glob_without_match_and_missing_input_are_usage_errors(tmp_path):
    with pytest.raises(UsageError, match="no file matches"):
        args = parse(["sharpness", "--before", str(tmp_path / "*.png"), "--after", "x.png"])
        args.func(args)
    with pytest.raises(UsageError, match="give IMAGE"):
        args = parse(["sharpness"])
        args.func(args)


def test_given_threshold_is_used(tmp_path, capsys):
    path = save8(disc_image(), tmp_path / "a.png")
    out = run_json(["sharpness", path, "--threshold", "0.05", "--no-plot"], capsys)
    assert out["threshold"] == 0.05 and out["images"][0]["threshold"] == 0.05


# --- --from-run ------------------------------------------------------------------------------------

def make_run(run_dir, amplitudes_rad, burst=None):
    """A run dir as docs/interfaces.md describes: record.json variants + cycle CSVs (1 kHz, 1 s)."""
    run_dir.mkdir()
    t = np.arange(0.0, 1.0, 0.001)
    variants = []
    for (label, decoupling), amp in amplitudes_rad.items():
        bx = amp * np.sin(2 * np.pi * 12 * t)
        by = amp * np.cos(2 * np.pi * 7 * t)
        if burst is not None:
            bx = np.where((t >= burst) & (t < burst + 0.02), bx, 0.0)
            by = np.zeros_like(t)
        rows = np.column_stack([t, np.zeros_like(t), bx, by])
        np.savetxt(run_dir / f"{label}.csv", rows, delimiter=",", comments="",
                   header="t_s,theta_pitch_rad,boresight_x_rad,boresight_y_rad")
        variants.append({"label": label, "slug": label, "controller": "smc-cmac", "decoupling": decoupling,
                         "measurements": [], "data": f"{label}.csv"})
    (run_dir / "record.json").write_text(json.dumps({"protocol": "pointing-accuracy", "variants": variants}))
    return run_dir


def test_from_run_blurs_by_each_variants_motion(tmp_path, capsys):
    run = make_run(tmp_path / "run", {("decoupling off", False): 2e-4, ("decoupling on", True): 2e-5})
    sharp = save8(disc_image(), tmp_path / "sharp.png")
    out = run_json(["sharpness", "--from-run", str(run), "--image", sharp,
                    "--save-blurred", str(tmp_path / "blurred")], capsys)
    off, on = out["variants"]
    assert (off["decoupling"], on["decoupling"]) == (False, True)
    assert off["blur_rms_px"] > 5 * on["blur_rms_px"] > 0
    assert out["reference"]["edge_strength"] > on["edge_strength"] > off["edge_strength"]
    assert out["reference"]["normalized"] == 1.0
    assert on["normalized"] == pytest.approx(on["edge_strength"] / out["reference"]["edge_strength"])
    assert (out["exposure_s"], out["focal_length_m"], out["pixel_pitch_m"]) == (0.02, 0.1, 5.5e-6)
    assert out["plot"] == str(run / "sharpness.png") and (run / "sharpness.png").is_file()
    with Image.open(off["blurred_image"]) as im:
        assert im.size == (128, 128)


def test_from_run_default_window_is_the_largest_motion(tmp_path, capsys):
    run = make_run(tmp_path / "run", {("only", True): 1e-4}, burst=0.7)
    sharp = save8(disc_image(), tmp_path / "sharp.png")
    worst = run_json(["sharpness", "--from-run", str(run), "--image", sharp, "--no-plot"], capsys)
    still = run_json(["sharpness", "--from-run", str(run), "--image", sharp, "--at-s", "0.2", "--no-plot"], capsys)
    assert 0.69 <= worst["variants"][0]["start_s"] <= 0.71
    assert still["variants"][0]["blur_rms_px"] == pytest.approx(0.0, abs=1e-9)
    assert still["variants"][0]["edge_strength"] == pytest.approx(still["reference"]["edge_strength"], rel=1e-6)
    assert worst["variants"][0]["edge_strength"] < still["variants"][0]["edge_strength"]


def test_from_run_camera_and_exposure_from_profile_and_options(tmp_path, capsys):
    run = make_run(tmp_path / "run", {("v", True): 1e-4})
    sharp = save8(disc_image(), tmp_path / "sharp.png")
    profile = tmp_path / "cam.yaml"
    profile.write_text("extends: sim\nname: cam\nimaging: {focal_length_m: 0.3, pixel_pitch_m: 1.0e-5, "
                       "exposure_s: 0.01, edge_threshold: 0.03}\n")
    base = ["--profile", str(profile), "sharpness", "--from-run", str(run), "--image", sharp, "--no-plot"]
    out = run_json(base, capsys)
    assert (out["focal_length_m"], out["pixel_pitch_m"], out["exposure_s"], out["threshold"]) == (0.3, 1e-5, 0.01, 0.03)
    out = run_json(base + ["--focal-length-m", "0.05", "--exposure-s", "0.004"], capsys)
    assert (out["focal_length_m"], out["exposure_s"]) == (0.05, 0.004)


@pytest.mark.parametrize("problem, extra, message", [
    ("no record", [], "record.json: missing"),
    ("no column", [], "missing column.*boresight_y_rad"),
    ("late", ["--at-s", "0.99"], "--at-s 0.99"),
    ("long", ["--exposure-s", "5"], "longer than the record"),
    ("no image", None, "needs --image"),
])
def test_from_run_bad_input_is_a_usage_error(tmp_path, problem, extra, message):
    run = make_run(tmp_path / "run", {("v", True): 1e-4})
    if problem == "no record":
        (run / "record.json").unlink()
    if problem == "no column":
        (run / "v.csv").write_text("t_s,boresight_x_rad\n0.0,0.0\n0.001,0.0\n")
    sharp = save8(disc_image(), tmp_path / "sharp.png")
    argv = ["sharpness", "--from-run", str(run), "--no-plot"] + (["--image", sharp] + extra if extra is not None else [])
    args = parse(argv)
    with pytest.raises(UsageError, match=message):
        args.func(args)


@pytest.mark.parametrize("extra, message", [
    (["--threshold", "0"], "--threshold: must be a number > 0"),
    (["--focal-length-m", "0.2"], "--focal-length-m: only with --from-run"),
    (["--at-s", "0.1"], "--at-s: only with --from-run"),
])
def test_bad_options_for_images_are_usage_errors(tmp_path, extra, message):
    args = parse(["sharpness", save8(disc_image(), tmp_path / "a.png"), "--no-plot", *extra])
    with pytest.raises(UsageError, match=message):
        args.func(args)


@pytest.mark.parametrize("record, message", [
    ("[" * 100_000 + "]" * 100_000, "record.json: .*nest"),
    ('{"variants": [], "seed": ' + "9" * 5000 + "}", "record.json: .*seed"),
    ('{"protocol": "pointing-accuracy", "variants": "x"}', "record.json: variants"),
])
def test_from_run_reads_the_record_through_the_bounded_record_reader(tmp_path, record, message):
    run = make_run(tmp_path / "run", {("v", True): 1e-4})
    (run / "record.json").write_text(record)
    args = parse(["sharpness", "--from-run", str(run), "--no-plot", "--image", save8(disc_image(), tmp_path / "s.png")])
    with pytest.raises(UsageError, match=message):
        args.func(args)
