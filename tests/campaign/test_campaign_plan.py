"""Campaign draws (`--vary`) and plans: what each spec matches, how each run draws, and the model fixed
before any draw."""

import pytest

from arssp_hil.campaign.plan import plan
from arssp_hil.campaign.vary import get_path, parse_vary
from arssp_hil.errors import UsageError
from arssp_hil.profile import load_profile

SIM = load_profile("sim").data


def test_a_star_matches_every_key_at_its_level_and_each_gets_its_own_draw():
    draws = parse_vary("plant.motors.*.k_t=±20%", SIM)
    assert [d.name for d in draws] == ["plant.motors.roll.k_t", "plant.motors.pitch.k_t", "plant.motors.azimuth.k_t"]
    _, runs = plan(SIM, ["plant.motors.*.k_t=±20%"], 50, seed=3)
    nominal = SIM["plant"]["motors"]["roll"]["k_t"]
    for run in runs:
        ks = [run.params[f"plant.motors.{a}.k_t"] for a in ("roll", "pitch", "azimuth")]
        assert all(0.8 * nominal <= k <= 1.2 * nominal for k in ks) and len(set(ks)) == 3


def test_a_list_is_scaled_as_a_whole_unless_the_path_names_an_element():
    _, (whole,) = plan(SIM, ["plant.inertia_kg_m2.roll=±20%"], 1, seed=1)
    nominal = SIM["plant"]["inertia_kg_m2"]["roll"]
    ratios = {round(v / n, 12) for v, n in zip(whole.params["plant.inertia_kg_m2.roll"], nominal)}
    assert len(ratios) == 1 and ratios != {1.0}
    _, (one,) = plan(SIM, ["plant.inertia_kg_m2.roll.1=0.01..0.02"], 1, seed=1)
    assert 0.01 <= one.params["plant.inertia_kg_m2.roll.1"] <= 0.02


def test_grids_combine_as_a_product_with_n_random_samples_at_every_point():
    _, runs = plan(SIM, ["controllers.smc.c=[5, 10]", "controllers.smc.eta=[0.1, 0.2, 0.3]",
                         "plant.motors.pitch.k_e=±10%"], 2, seed=0)
    points = [(r.params["controllers.smc.c"], r.params["controllers.smc.eta"]) for r in runs]
    assert len(runs) == 12 and sorted(set(points)) == [(c, e) for c in (5, 10) for e in (0.1, 0.2, 0.3)]
    assert all(points.count(p) == 2 for p in set(points))


def test_each_run_is_a_pure_function_of_the_campaign_seed_and_its_index():
    _, five = plan(SIM, ["plant.motors.*.R_ohm=±20%"], 5, seed=11)
    _, ten = plan(SIM, ["plant.motors.*.R_ohm=±20%"], 10, seed=11)
    _, other = plan(SIM, ["plant.motors.*.R_ohm=±20%"], 5, seed=12)
    assert [(r.seed, r.params) for r in five] == [(r.seed, r.params) for r in ten[:5]]
    assert [r.params for r in five] != [r.params for r in other]


def test_the_controllers_model_is_fixed_from_the_unvaried_profile():
    base, (run,) = plan(SIM, ["plant.motors.*.k_t=±20%"], 1, seed=0)
    assert base["model"]["motors"] == SIM["plant"]["motors"]  # sim has no model: it copied the plant
    assert run.params["plant.motors.roll.k_t"] != base["model"]["motors"]["roll"]["k_t"]


@pytest.mark.parametrize("spec, words", [
    ("plant.motors.*.k_q=±20%", "matches nothing"),
    ("plant.inertia_kg_m2.roll=1..2", "is a list; an absolute range"),
    ("plant.motors.roll.k_t=lots", "expected ±P%, a..b"),
    ("plant.motors.roll.k_t=2..1", "needs a < b"),
    ("name=±5%", "not a number"),
    ("plant.motors.roll.k_t=±150%", "between 0 and 100"),
])
def test_a_spec_that_cannot_be_drawn_is_a_usage_error_naming_it(spec, words):
    with pytest.raises(UsageError, match=words):
        plan(SIM, [spec], 1, seed=0)


def test_a_draw_the_profile_does_not_allow_is_refused_before_any_run():
    with pytest.raises(UsageError, match=r"run 0 .* would not be a valid profile: plant.motors.roll.R_ohm"):
        plan(SIM, ["plant.motors.roll.R_ohm=-2..-1"], 1, seed=0)


@pytest.mark.parametrize("extra, words", [
    (["--vary", "plant.motors.pitch.k_t=±20%"], "the plant is simulated only on a virtual backend"),
    (["--vary", "controllers.smc.c=[5,10]", "--workers", "2"], "its runs go one at a time"),
    (["--vary", "controllers.smc.c=[5,10]", "--scheduler", "tcp://127.0.0.1:1"], "its runs go one at a time"),
])
def test_a_campaign_on_external_devices_never_runs_two_runs_at_once_on_them(tmp_path, capsys, extra, words):
    from arssp_hil.cli import main

    assert main(["sweep", "paper-sim", "--profile", "vcan", "--out", str(tmp_path / "c"), *extra]) == 2
    assert words in capsys.readouterr().err and not (tmp_path / "c").exists()


def test_a_campaign_beyond_the_run_limit_is_refused_before_anything_is_drawn():
    with pytest.raises(UsageError, match=r"--runs 50000 × 3 grid points = 150000 runs: at most 100000"):
        plan(SIM, ["controllers.smc.c=[5, 10, 20]"], 50_000, seed=0)


@pytest.mark.parametrize("workers", ["0", "257"])
def test_a_worker_count_outside_its_range_is_refused(tmp_path, capsys, workers):
    from arssp_hil.cli import main

    assert main(["sweep", "paper-sim", "--bare", "--vary", "controllers.smc.c=[5]", "--workers", workers,
                 "--out", str(tmp_path / "c")]) == 2
    assert "--workers: expected 1 to 256" in capsys.readouterr().err and not (tmp_path / "c").exists()


def test_a_large_plan_is_refused_when_an_end_of_a_range_is_not_allowed_however_rare_the_draw():
    from arssp_hil.campaign.plan import VALIDATE_EXACTLY

    with pytest.raises(UsageError, match=r"a draw at the ends of its ranges \(controllers.smc.c=5, "
                                         r"plant.motors.roll.R_ohm=0.0\) would not be a valid profile"):
        plan(SIM, ["controllers.smc.c=[5, 10]", "plant.motors.roll.R_ohm=0..1e6"], VALIDATE_EXACTLY, seed=0)
    _, runs = plan(SIM, ["controllers.smc.c=[5, 10]", "plant.motors.roll.R_ohm=1e-3..1e6"], VALIDATE_EXACTLY, seed=0)
    assert len(runs) == 2 * VALIDATE_EXACTLY


def test_many_random_keys_are_validated_at_each_ones_ends_and_all_at_once():
    from arssp_hil.campaign.plan import MAX_CORNERS, _end_combinations

    _, few = plan(SIM, ["plant.motors.*.k_t=±10%"], 1, seed=0)
    assert len(_end_combinations(few)) == 2 ** len(few._randoms) <= MAX_CORNERS
    _, many = plan(SIM, ["plant.motors.*.k_t=±10%", "plant.motors.*.R_ohm=±10%", "plant.motors.*.k_e=±10%"], 1, seed=0)
    k = len(many._randoms)
    assert 2 ** k > MAX_CORNERS
    combos = _end_combinations(many)
    assert len(combos) == 2 + 2 * k
    nominal = [get_path(many.base, d.path) for d in many._randoms]
    lows = [n * 0.9 for n in nominal]
    assert combos[0] == pytest.approx(lows) and combos[2] == pytest.approx([lows[0], *nominal[1:]])
