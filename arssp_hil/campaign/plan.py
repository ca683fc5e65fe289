"""A campaign's runs: each run's parameters and seed, a pure function of (campaign seed, run index).

The controllers' model is fixed from the unvaried profile before any draw: the base profile carries
`model:` = what the unvaried profile's controllers would know (its `model:`, or `plant:`'s values),
so varying `plant.…` varies the truth only and a campaign never runs with perfect knowledge unless
it varies `model.…` alike; `model_error:` stays and still scales that model. Grids: every `[…]`
spec is one dimension (all the keys it matches take the same grid value); `--runs N` draws N random
samples at every point of their product. Run i is grid point i // N, sample i % N; its random
draws come from numpy's generator seeded with (seed, i), its run seed from (seed, i, 1).

Every run's profile is validated before any run starts: each of a plan of at most VALIDATE_EXACTLY
runs; of a larger plan the first VALIDATE_EXACTLY runs and every grid point with its random keys at
the ends of their ranges (every combination of ends up to MAX_CORNERS, else each key's ends alone and
all keys' at once). What a profile checks of a number is a range or an inequality between numbers,
so a draw inside those ends validates as they do; each run's process validates its profile again.
"""

from __future__ import annotations

import copy
import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from arssp_hil.campaign.vary import Draw, apply_values, get_path, parse_vary
from arssp_hil.control.knowledge import controller_model
from arssp_hil.errors import ProfileError, UsageError
from arssp_hil.profile import validate

RUN_SEED_LIMIT = 2**31 - 1
MAX_RUNS = 100_000  # a campaign's runs in all (grid points × --runs): each is a run directory on disk
VALIDATE_QUIETLY = 200  # a validation of more profiles shows its progress
VALIDATE_STEP = 100
VALIDATE_EXACTLY = 1000  # a plan of more runs validates its first runs and its ranges' ends
MAX_CORNERS = 256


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


class Plan(Sequence):
    """Every run of a campaign, each built when asked for (`plan[i]`, iteration): memory independent
    of the number of runs."""

    def __init__(self, base: dict, grids: list, randoms: list, runs: int, seed: int):
        self.base, self._grids, self._randoms, self._runs, self._seed = base, grids, randoms, runs, seed
        self._points = math.prod(len(values) for _, values in grids)

    def __len__(self) -> int:
        return self._runs * self._points

    def __getitem__(self, index):
        if isinstance(index, slice):
            return [self[i] for i in range(len(self))[index]]
        if not 0 <= index < len(self):
            raise IndexError(index)
        point, digits = index // self._runs, []
        for _, grid in reversed(self._grids):  # the last grid varies fastest, as itertools.product
            point, i = divmod(point, len(grid))
            digits.append(i)
        values = {}
        for (paths, grid), i in zip(self._grids, reversed(digits)):
            values.update({path: copy.deepcopy(grid[i]) for path in paths})
        rng = np.random.default_rng([self._seed, index])
        for draw in self._randoms:
            values[draw.path] = _draw(draw, get_path(self.base, draw.path), rng)
        run_seed = int(np.random.default_rng([self._seed, index, 1]).integers(RUN_SEED_LIMIT))
        return PlannedRun(index, run_seed, values)


def plan(tree: dict, vary: list[str], runs: int, seed: int, progress=None) -> tuple[dict, Plan]:
    """(base tree, every run) for `--vary` specs on the unvaried profile `tree`; each run's profile
    is validated here, so a draw outside what the profile allows is a usage error before any run
    (`progress`, if given, is told how far the validation is)."""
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
    out = Plan(base, grids, [d for d in draws if d.kind != "grid"], runs, seed)
    _validate_all(out, progress)
    return base, out


def _validate_all(runs: Plan, progress) -> None:
    """Validate the plan's profiles (the module docstring), reporting progress when there are more
    than VALIDATE_QUIETLY of them."""
    combos = _end_combinations(runs) if len(runs) > VALIDATE_EXACTLY else []
    if runs._points * len(combos) + VALIDATE_EXACTLY >= len(runs):
        checks, total = _exact(runs, range(len(runs))), len(runs)
    else:
        checks = itertools.chain(_exact(runs, range(VALIDATE_EXACTLY)), _at_ends(runs, combos))
        total = VALIDATE_EXACTLY + runs._points * len(combos)
    shown = progress is not None and total > VALIDATE_QUIETLY
    if shown:
        progress.start("validating the campaign's profiles", total, unit="runs")
    try:
        for checked, (what, values) in enumerate(checks, start=1):
            try:
                validate(apply_values(runs.base, values))
            except ProfileError as exc:
                raise UsageError(f"{what()} would not be a valid profile: " + "; ".join(exc.problems)) from None
            if shown and checked % VALIDATE_STEP == 0:
                progress.update(checked, f"{checked}/{total} validated")
    finally:
        if shown:
            progress.finish()


def _exact(runs: Plan, indices):
    """(description, values) of each run of `indices`."""
    for i in indices:
        run = runs[i]
        yield (lambda run=run: f"run {run.index} ({_describe_values(run.values)})"), run.values


def _end_combinations(runs: Plan) -> list[tuple]:
    """The random keys' values to validate at: every combination of their ranges' ends (at most
    MAX_CORNERS), else all at their low ends, all at their high ends, and each key's ends alone."""
    nominal = [get_path(runs.base, d.path) for d in runs._randoms]
    ends = [(_value(d, n, d.low), _value(d, n, d.high)) for d, n in zip(runs._randoms, nominal)]
    if 2 ** len(ends) <= MAX_CORNERS:
        return list(itertools.product(*ends))
    alone = [(*nominal[:k], end, *nominal[k + 1:]) for k, pair in enumerate(ends) for end in pair]
    return [tuple(low for low, _ in ends), tuple(high for _, high in ends), *alone]


def _at_ends(runs: Plan, combos: list[tuple]):
    """(description, values) of every grid point with the random keys at each of `combos`."""
    random_paths = [d.path for d in runs._randoms]
    for point in range(runs._points):
        grid = {p: v for p, v in runs[point * runs._runs].values.items() if p not in random_paths}
        for combo in combos:
            values = {**grid, **dict(zip(random_paths, combo))}
            yield (lambda values=values: f"a draw at the ends of its ranges ({_describe_values(values)})"), values


def _draw(draw: Draw, nominal, rng):
    return _value(draw, nominal, rng.uniform(draw.low, draw.high))


def _value(draw: Draw, nominal, x: float):
    """The value of `draw`'s key for the uniform number `x` (absolute: x itself; relative: nominal × x)."""
    if draw.kind == "absolute":
        return float(x)
    if isinstance(nominal, list):
        return [float(v) * x for v in nominal]
    return float(nominal) * x


def _plain(value):
    if isinstance(value, list):
        return [_plain(v) for v in value]
    return float(value) if isinstance(value, (float, np.floating)) else value


def _describe_values(values: dict) -> str:
    return ", ".join(f"{'.'.join(map(str, k))}={_plain(v)}" for k, v in values.items()) or "no parameters"
