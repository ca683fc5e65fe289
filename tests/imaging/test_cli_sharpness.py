"""`arssp-hil sharpness` through the main CLI, on synthetic images and on a real run's boresight trace."""

import pytest
import json

import numpy as np
from PIL import Image

from arssp_hil.cli import main


def checkerboard(path, blur=0):
    img = (np.indices((128, 128)).sum(axis=0) // 16 % 2 * 255).astype(np.uint8)
    if blur:
        kernel = np.ones(blur) / blur
        img = np.apply_along_axis(lambda r: np.convolve(r, kernel, mode="same"), 1, img.astype(float)).astype(np.uint8)
    Image.fromarray(img).save(path)
    return str(path)


def test_sharpness_json_ranks_a_sharp_image_above_a_blurred_one(tmp_path, capsys):
    sharp, blurred = checkerboard(tmp_path / "sharp.png"), checkerboard(tmp_path / "blurred.png", blur=7)
    assert main(["sharpness", sharp, blurred, "--json", "--no-plot"]) == 0
    out = json.loads(capsys.readouterr().out)
    values = {entry["name"].split("/")[-1]: entry for entry in out["images"]}
    assert values["sharp.png"]["edge_strength"] > values["blurred.png"]["edge_strength"]
    assert values["sharp.png"]["normalized"] == 1.0 > values["blurred.png"]["normalized"]


def test_sharpness_of_an_unreadable_file_exits_2_naming_it(tmp_path, capsys):
    bad = tmp_path / "not-an-image.png"
    bad.write_text("hello")
    assert main(["sharpness", str(bad), "--no-plot"]) == 2
    err = capsys.readouterr().err
    assert "not-an-image.png" in err and "Traceback" not in err


@pytest.mark.slow
def test_sharpness_from_a_recorded_run(tmp_path, capsys):
    run = tmp_path / "run"
    assert main(["run", "paper-sim", "--bare", "--quiet", "--controller", "smc", "--decoupling", "compare",
                 "--out", str(run)]) in (0, 1)
    capsys.readouterr()
    image = checkerboard(tmp_path / "scene.png")
    assert main(["sharpness", "--from-run", str(run), "--image", image, "--json", "--no-plot"]) == 0
    text = capsys.readouterr().out
    assert "decoupling off" in text and "decoupling on" in text
