"""The plant step compiled against the same step run as Python, one step at a time.

Each comparison puts both plants in the same state (angles, rates, currents, the sliding friction's
sign from the last substep, the step count) and steps both once with the same voltages: a whole
run could part by one ulp at a stick/slip decision and then differ for good, so the runs below are
re-synchronised to the Python plant's state before every step. Agreement is bit for bit.
"""

import json
import math
import os
import subprocess
import sys
import textwrap
import zlib
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import yaml

from arssp_hil.cli import main
from arssp_hil.model import MotorParams, Plant, PlantParams
from arssp_hil.model.base_motion import RandomVibration, Sines, Still

SIM_YAML = Path(__file__).resolve().parents[2] / "bench_profiles" / "sim.yaml"
REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def sim():
    return PlantParams.from_profile(yaml.safe_load(SIM_YAML.read_text()))


def _replace(params, **kw):
    fields = dict(params.__dict__)
    fields.update(kw)
    return PlantParams(**fields)


def _inductive(sim):
    """Roll and azimuth with L = 1 mH (τ = 0.5 ms, R h / L = 0.5), pitch static (L = 0)."""
    m = sim.motors
    coil = [MotorParams(x.k_t, x.k_e, x.n, x.R_ohm, L_H=1e-3, b_m=x.b_m) for x in (m[0], m[2])]
    return _replace(sim, motors=(coil[0], m[1], coil[1]))


def _sine(amp, f_hz, phase=0.0):
    w = 2 * math.pi * f_hz
    return lambda t: (amp * math.sin(w * t + phase), amp * w * math.cos(w * t + phase),
                      -amp * w * w * math.sin(w * t + phase))


def _hermite(t0, dt, q0, v0, q1, v1):
    """A cubic Hermite segment over [t0, t0 + dt] (the CSP drive's trajectory), (θ, θ', θ'')."""
    def f(t):
        s = (t - t0) / dt
        h00, h10, h01, h11 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s, -2 * s**3 + 3 * s**2, s**3 - s**2
        d00, d10, d01, d11 = 6 * s**2 - 6 * s, 3 * s**2 - 4 * s + 1, -6 * s**2 + 6 * s, 3 * s**2 - 2 * s
        a00, a10, a01, a11 = 12 * s - 6, 6 * s - 4, -12 * s + 6, 6 * s - 2
        return (h00 * q0 + h10 * dt * v0 + h01 * q1 + h11 * dt * v1,
                (d00 * q0 + d10 * dt * v0 + d01 * q1 + d11 * dt * v1) / dt,
                (a00 * q0 + a10 * dt * v0 + a01 * q1 + a11 * dt * v1) / dt**2)
    return f


def _pair(params, base, prescribed=None):
    return (Plant(params, base, prescribed=prescribed, jit=False),
            Plant(params, base, prescribed=prescribed, jit=True))


def _set_state(plant, steps, theta, theta_dot, current_A, sign):
    plant._steps = steps
    plant.t_s = steps * plant.params.dt_s
    plant.theta, plant.theta_dot = np.array(theta, dtype=float), np.array(theta_dot, dtype=float)
    plant.current_A = np.array(current_A, dtype=float)
    plant._sign[:] = [float(s) for s in sign]


def _copy_state(src, dst):
    _set_state(dst, src._steps, src.theta, src.theta_dot, src.current_A, src._sign)


def _assert_same(py, jit):
    for name in ("theta", "theta_dot", "current_A"):
        np.testing.assert_array_equal(getattr(jit, name), getattr(py, name), err_msg=name)
    np.testing.assert_array_equal(jit.gyro_mean_rates(), py.gyro_mean_rates(), err_msg="gyro means")
    assert list(jit._sign) == list(py._sign)
    assert jit.t_s == py.t_s


def _step_both_from(py, jit, state, u_V):
    _set_state(py, *state)
    _set_state(jit, *state)
    py.step(u_V)
    jit.step(u_V)
    _assert_same(py, jit)
    return py


def _u_at(params, axis, torque_Nm):
    """The voltage whose static current gives `torque_Nm` at the axis with the axis at rest."""
    m = params.motors[axis]
    return torque_Nm * m.R_ohm / (m.n * m.k_t)


@pytest.mark.parametrize("factor, sticks", [(1 - 1e-9, True), (1 + 1e-9, False)])
@pytest.mark.parametrize("axis", [0, 1, 2])
def test_breakaway_torque_just_below_and_above_F_m(sim, axis, factor, sticks):
    """All axes at rest (stick candidates): the drive on `axis` a hair under / over its F_m."""
    py, jit = _pair(sim, Still())
    u = [0.0, 0.0, 0.0]
    u[axis] = _u_at(sim, axis, factor * sim.friction[axis].F_m_Nm)
    out = _step_both_from(py, jit, (7, [0.01, -0.02, 0.3], [0.0] * 3, [0.0] * 3, [0.0] * 3), u)
    assert (out.theta_dot[axis] == 0.0) == sticks


@pytest.mark.parametrize("factor, candidate", [(1 - 1e-9, True), (1 + 1e-9, False)])
@pytest.mark.parametrize("drive", [0.5, 1.5])
def test_rate_just_inside_and_outside_the_stick_band(sim, factor, candidate, drive):
    """Pitch rate a hair under / over α, with a drive (× F_m) that holds it or breaks it away; one
    substep a step, so the step's only stick/slip decision is the one at this state."""
    alpha = sim.friction[1].alpha_rad_s
    params = _replace(sim, substeps=1)
    py, jit = _pair(params, Still())
    u = [0.0, _u_at(params, 1, drive * params.friction[1].F_m_Nm), 0.0]
    out = _step_both_from(py, jit, (3, [0.0] * 3, [0.0, factor * alpha, 0.0], [0.0] * 3,
                                    [0.0, 1.0, 0.0]), u)
    held = out.theta_dot[1] == 0.0
    assert held == (candidate and drive < 1.0)


@pytest.mark.parametrize("prev_sign", [1.0, -1.0, 0.0])
def test_rate_reversed_against_the_last_friction_sign(sim, prev_sign):
    """|θ'| ≫ α but opposite to the friction the axis slid with: a stick candidate only then."""
    py, jit = _pair(sim, Still())
    _step_both_from(py, jit, (11, [0.0] * 3, [0.0, -0.01, 0.0], [0.0] * 3, [0.0, prev_sign, 0.0]),
                    [0.0, 0.0, 0.0])


CASES = {
    "still": lambda sim: (sim, Still(), None),
    "sines base": lambda sim: (sim, Sines([0.01, 0.02, 0.005], [1.0, 0.7, 2.0], [0.1, 0.0, 0.3]),
                               None),
    "random base, inductive": lambda sim: (_inductive(sim),
                                           RandomVibration([1e-3, 1e-3, 5e-4], (0.5, 10.0), seed=3,
                                                           period_s=10.0), None),
    "friction off": lambda sim: (_replace(sim, friction_enabled=False), Sines([0.02, 0.0, 0.0],
                                                                              [1.5, 0.0, 0.0]), None),
    "prescribed constant": lambda sim: (sim, Still(), {2: lambda t: (0.2, 0.0, 0.0)}),
    "prescribed sines, inductive": lambda sim: (_inductive(sim), Sines([0.01, 0.0, 0.0],
                                                                       [1.0, 0.0, 0.0]),
                                                {0: _sine(0.03, 2.0), 2: _sine(0.02, 3.0, 1.0)}),
}


@pytest.mark.parametrize("case", list(CASES))
def test_sampled_states_one_step(sim, case):
    """Random states: angles, rates mixed from 0, ±α(1 ± 1e-9) and large values, currents,
    last friction signs, step counts and voltages (some at ±F_m's voltage)."""
    params, base, prescribed = CASES[case](sim)
    py, jit = _pair(params, base, prescribed)
    rng = np.random.default_rng(zlib.crc32(case.encode()))
    alphas = np.array([f.alpha_rad_s for f in params.friction])
    u_fm = np.array([_u_at(params, j, params.friction[j].F_m_Nm) for j in range(3)])
    free = np.array([j not in (prescribed or {}) for j in range(3)])
    held = moved = 0
    for _ in range(120):
        kind = rng.integers(0, 4, 3)
        rate = np.where(kind == 0, 0.0, np.where(kind == 1, alphas * rng.choice([1 - 1e-9, 1 + 1e-9], 3)
                                                 * rng.choice([-1, 1], 3), rng.normal(0, 0.05, 3)))
        rate = np.where(kind == 3, rate * 1e-3, rate)
        u = np.where(rng.random(3) < 0.5, u_fm * rng.choice([-1, 1], 3) * rng.choice([1 - 1e-9, 1 + 1e-9], 3),
                     rng.normal(0, 2.0, 3))
        state = (int(rng.integers(0, 20_000)), rng.uniform(-0.3, 0.3, 3), rate,
                 rng.normal(0, 0.3, 3), rng.choice([-1.0, 0.0, 1.0], 3))
        out = _step_both_from(py, jit, state, u)
        held += int(np.sum(free & (out.theta_dot == 0.0)))
        moved += int(np.sum(free & (out.theta_dot != 0.0)))
    assert moved > 0
    if params.friction_enabled:
        assert held > 0          # the samples reach both sides of the stick/slip decision


def test_runs_resynchronised_every_step_through_stick_slip_and_changing_prescriptions(sim):
    """3000 steps of a slowly reversing drive (the axes stick and break away again and again), the
    kernel plant put back on the Python plant's state before each step; the prescription changes
    between steps as the CAN rig's position drive does it (set for a step, then removed)."""
    params = _inductive(sim)
    py, jit = _pair(params, Sines([0.002, 0.003, 0.0], [0.5, 0.8, 0.0]))
    transitions = 0
    for k in range(3000):
        t = k * params.dt_s
        u = [_u_at(params, j, 1.3 * params.friction[j].F_m_Nm) * math.sin(2 * math.pi * 3.0 * t + j)
             for j in range(3)]
        for plant in (py, jit):
            if 1000 <= k < 1500 and k % 2 == 0:
                plant.prescribed[2] = _hermite(t, params.dt_s, 0.1, 0.0, 0.1 + 1e-4, 0.1)
            else:
                plant.prescribed.pop(2, None)
        _copy_state(py, jit)
        was_stuck = py.theta_dot == 0.0
        py.step(u)
        jit.step(u)
        _assert_same(py, jit)
        transitions += int(np.sum(was_stuck != (py.theta_dot == 0.0)))
    assert transitions > 20


class _Turning:
    """A base turning at a fixed rate ω_b (only `sample(t).omega_b` is read)."""

    def __init__(self, omega_b):
        self.state = SimpleNamespace(omega_b=omega_b)

    def sample(self, t_s):
        return self.state


def test_compiled_nominal_dynamics_and_gyros_match_python(sim):
    """The decoupler's compiled h and M rows, and with them the frames' carried accelerations
    (GimbalDynamics(jit=True)), and the compiled gyros of a kernel Plant equal the Python reference
    bit for bit, at random states; with a Python int among the inputs too (the compiled functions
    convert it, they do not fail or recompile)."""
    from arssp_hil.model.dynamics import GimbalDynamics
    from arssp_hil.model.kinematics import gyro_rates

    inertia = sim.inertia_kg_m2
    py, jit = GimbalDynamics(*inertia), GimbalDynamics(*inertia, jit=True)
    plant = Plant(sim, Still(), jit=True)
    rng = np.random.default_rng(16)
    for _ in range(200):
        q, qd, qdd, wb, wbd = (tuple(rng.normal(0, s, 3).tolist()) for s in (0.3, 0.5, 4.0, 0.2, 3.0))
        assert jit.bias_and_mass_rows(q, qd, wb, wbd) == py.bias_and_mass_rows(q, qd, wb, wbd)
        assert jit.bias_mass_rows_carried(q, qd, qdd, wb, wbd) == \
            py.bias_mass_rows_carried(q, qd, qdd, wb, wbd)
        plant.theta, plant.theta_dot = np.array(q), np.array(qd)
        plant.base_motion = _Turning(wb)
        assert plant.gyro_rates().tolist() == gyro_rates(q, qd, wb).tolist()
    assert jit.bias_and_mass_rows((0, 0.1, 0), qd, wb, (1, 0, 0)) == \
        py.bias_and_mass_rows((0, 0.1, 0), qd, wb, (1, 0, 0))
    assert jit.bias_mass_rows_carried((0, 0.1, 0), qd, (2, 0, 0), wb, (1, 0, 0)) == \
        py.bias_mass_rows_carried((0, 0.1, 0), qd, (2, 0, 0), wb, (1, 0, 0))


@pytest.mark.slow
def test_paper_sim_bare_whole_run_matches(tmp_path, monkeypatch):
    """Smoke check: the whole paper-sim (one variant) with and without the kernel."""
    records = {}
    for flag in ("0", "1"):
        monkeypatch.setenv("ARSSP_HIL_JIT", flag)
        out = tmp_path / f"jit{flag}"
        main(["run", "paper-sim", "--bare", "--quiet", "--controller", "smc-cmac", "--decoupling",
              "on", "--out", str(out)])
        records[flag] = json.loads((out / "record.json").read_text())
    (v0,), (v1,) = records["0"]["variants"], records["1"]["variants"]
    assert [m["value"] for m in v1["measurements"]] == pytest.approx(
        [m["value"] for m in v0["measurements"]], rel=1e-9, abs=1e-12)
    assert (tmp_path / "jit1" / v1["data"]).read_text() == (tmp_path / "jit0" / v0["data"]).read_text()


def _python(code, **env):
    proc = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True,
                          text=True, cwd=REPO, env={**os.environ, **env}, timeout=600)
    assert proc.returncode == 0, proc.stderr
    return proc.stdout


def test_jit_off_never_imports_numba():
    out = _python("""
        import sys
        import arssp_hil.cli, arssp_hil.model
        from arssp_hil.model import Plant, PlantParams
        from arssp_hil.model.base_motion import Still
        from arssp_hil.model.jit import ensure_compiled
        from arssp_hil.profile import load_profile
        assert ensure_compiled(print) is None
        from arssp_hil.control import build_control_law
        data = load_profile("sim").data
        plant = Plant(PlantParams.from_profile(data), Still())
        plant.step([1.0, 0.0, 0.0])
        plant.gyro_rates()
        build_control_law(data, "smc-cmac", True)   # the decoupler's nominal dynamics: Python too
        print(plant.jit, "numba" in sys.modules)
    """, ARSSP_HIL_JIT="0")
    assert out.split() == ["False", "False"]


def test_importing_the_package_does_not_import_numba_with_jit_on():
    out = _python("""
        import sys
        import arssp_hil.cli, arssp_hil.model, arssp_hil.model.plant
        print("numba" in sys.modules)
    """, ARSSP_HIL_JIT="1")
    assert out.split() == ["False"]


@pytest.mark.slow
def test_first_run_compiles_and_says_so_then_the_cache_serves(tmp_path):
    """Cold cache: ensure_compiled says it compiles, once, naming the cache directory; a second
    process finds the kernel in the cache and says nothing."""
    code = """
        from arssp_hil.model.jit import ensure_compiled
        lines = []
        ensure_compiled(lines.append)
        print(len(lines))
        for line in lines:
            print(line)
    """
    cache = {"ARSSP_HIL_NUMBA_CACHE_DIR": str(tmp_path / "numba"), "ARSSP_HIL_JIT": "1"}
    cold = _python(code, **cache).splitlines()
    assert cold[0] == "1" and "compiling the plant kernel" in cold[1] and str(tmp_path / "numba") in cold[1]
    assert any((tmp_path / "numba").rglob("*.nbi"))
    warm = _python(code, **cache).splitlines()
    assert warm == ["0"]
