"""A campaign's runs: each run's parameters and seed, a pure function of (campaign seed, run index).

The controllers' model is fixed from the unvaried profile before any draw: the base profile carries
`model:` = what the unvaried profile's controllers would know (its `model:`, or `plant:`'s values),
so varying `plant.…` varies the truth only and a campaign never runs with perfect knowledge unless
it varies `model.…` alike; `model_error:` stays and still scales that model. Grids: every `[…]`
spec is one dimension (all the keys it matches take the same grid value); `--runs N` draws N random
samples at every point of their product. Run i is grid point i // N, sample i % N; its random
draws come from numpy's generator seeded with (seed, i), its run seed from (seed, i, 1).
"""

from __future__ import annotations

import copy
import itertools
import math
from dataclasses import dataclass

import numpy as np

from arssp_hil.campaign.vary import Draw, apply_values, get_path, parse_vary
from arssp_hil.control.knowledge import controller_model
from arssp_hil.errors import ProfileError, UsageError
from arssp_hil.profile import validate

RUN_SEED_LIMIT = 2**31 - 1
MAX_RUNS = 100_000  # a campaign's runs in all (grid points × --runs): each is a run directory on disk


@dataclass(frozen=True)
class PlannedRun:
    index: int
    seed: int
    values: dict  # concrete path tuple -> the value this run uses

    @property
    def params(self) -> dict:
        """The drawn parameters by dotted name (JSON-able), for the summary."""
        return {".".join(map(str, path)): _plain(value) for path, value in self.values.items()}


def base_tree(tree: dict) -> dict:
    """The unvaried profile with the controllers' model fixed (see the module docstring)."""
    out = copy.deepcopy(tree)
    out.pop("extends", None)
    out["model"] = controller_model({**tree, "model_error": {}})
    return out


def plan(tree: dict, vary: list[str], runs: int, seed: int) -> tuple[dict, list[PlannedRun]]:
    """(base tree, every run) for `--vary` specs on the unvaried profile `tree`; each run's profile
    is validated here, so a draw outside what the profile allows is a usage error before any run."""
    if runs < 1:
        raise UsageError(f"--runs: expected at least 1, got {runs}")
    base = base_tree(tree)
    by_spec = [parse_vary(text, base) for text in vary]
    draws = [d for spec in by_spec for d in spec]
    if len({d.path for d in draws}) != len(draws):
        raise UsageError("--vary: two specs match the same key; each key may be varied once")
    grids = [([d.path for d in spec], spec[0].values) for spec in by_spec if spec[0].kind == "grid"]
    n_points = math.prod(len(values) for _, values in grids)
    if runs * n_points > MAX_RUNS:
        raise UsageError(f"--runs {runs} × {n_points} grid points = {runs * n_points} runs: at most {MAX_RUNS}")
    points = list(itertools.product(*(values for _, values in grids))) or [()]
    randoms = [d for d in draws if d.kind != "grid"]
    out = []
    for index in range(runs * len(points)):
        values = {}
        for (paths, _), value in zip(grids, points[index // runs]):
            values.update({path: copy.deepcopy(value) for path in paths})
        rng = np.random.default_rng([seed, index])
        for draw in randoms:
            values[draw.path] = _draw(draw, get_path(base, draw.path), rng)
        run_seed = int(np.random.default_rng([seed, index, 1]).integers(RUN_SEED_LIMIT))
        out.append(PlannedRun(index, run_seed, values))
    for run in out:
        try:
            validate(apply_values(base, run.values))
        except ProfileError as exc:
            raise UsageError(f"run {run.index} ({_describe(run)}) would not be a valid profile: "
                             + "; ".join(exc.problems)) from None
    return base, out


def _draw(draw: Draw, nominal, rng):
    x = rng.uniform(draw.low, draw.high)
    if draw.kind == "absolute":
        return float(x)
    if isinstance(nominal, list):
        return [float(v) * x for v in nominal]
    return float(nominal) * x


def _plain(value):
    if isinstance(value, list):
        return [_plain(v) for v in value]
    return float(value) if isinstance(value, (float, np.floating)) else value


def _describe(run: PlannedRun) -> str:
    return ", ".join(f"{k}={v}" for k, v in run.params.items()) or "no parameters"
