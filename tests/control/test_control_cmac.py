"""CMAC addressing, learning variants, and the textbook CMAC-PID benchmark."""

import math

import numpy as np
import pytest

from arssp_hil.control import CMAC, PID, AxisMeas, AxisRef, CmacControl
from arssp_hil.errors import UsageError

N, C = 500, 5


def make(learning="plain", memory=10**6, q=1.34, beta=0.0, eta=0.1, momentum=0.04):
    return CMAC(N, C, memory, (-1.0, 1.0), eta, momentum, learning, q, beta)


def level_centre(cm, k):
    return cm.lo + k * (cm.hi - cm.lo) / (cm.levels - 1)


def test_each_input_activates_exactly_c_cells_and_neighbours_share_c_minus_1():
    cm = make()
    for k in range(N - 1):
        here = cm.addresses(level_centre(cm, k))
        there = cm.addresses(level_centre(cm, k + 1))
        assert len(set(here)) == C
        assert len(set(here) & set(there)) == C - 1
    far = set(cm.addresses(level_centre(cm, 10))) & set(cm.addresses(level_centre(cm, 10 + C)))
    assert not far


def test_inputs_outside_the_range_use_the_edge_levels():
    cm = make()
    assert cm.level(-5.0) == 0 and cm.level(5.0) == N - 1


def test_hashing_keeps_c_addresses_inside_the_smaller_memory():
    cm = make(memory=64)
    assert cm.hashed and cm.size == 64
    for x in np.linspace(-1.0, 1.0, 333):
        idx = cm.addresses(x)
        assert len(idx) == C and all(0 <= i < 64 for i in idx)


def test_learning_generalizes_to_neighbours_only():
    cm = make(momentum=0.0)
    x = level_centre(cm, 200)
    for _ in range(200):
        cm.output(x)
        cm.learn(1.0)
    assert cm.output(x) == pytest.approx(1.0, abs=1e-6)
    assert cm.output(level_centre(cm, 201)) == pytest.approx((C - 1) / C, abs=1e-6)
    assert cm.output(level_centre(cm, 200 + C)) == 0.0


def _train(cm, seed=3, steps=3000):
    rng = np.random.default_rng(seed)
    for x, target in zip(rng.uniform(-0.2, 0.2, steps), rng.normal(0.0, 1.0, steps)):
        cm.output(float(x))
        cm.learn(float(target))
    return cm.weights


def test_credit_assignment_with_q_zero_is_exactly_plain_cmac():
    plain = _train(make("plain"))
    ca0 = _train(make("ca", q=0.0))
    assert np.array_equal(plain, ca0)
    assert not np.array_equal(plain, _train(make("ca", q=1.34)))


def test_credit_assignment_gives_less_trained_cells_the_larger_share():
    cm = make("ca", momentum=0.0)
    x0, x1 = level_centre(cm, 100), level_centre(cm, 101)
    for _ in range(20):
        cm.output(x0)
        cm.learn(0.0)       # only counts the cells: the target equals the output, 0
    before = cm.weights
    cm.output(x1)
    cm.learn(1.0)
    delta = cm.weights - before
    new_cell = cm.addresses(x1)[-1]
    old_cells = cm.addresses(x1)[:-1]
    assert all(delta[new_cell] > 5 * delta[i] > 0 for i in old_cells)
    assert sum(delta[i] for i in cm.addresses(x1)) == pytest.approx(0.1)   # η ε in total


def test_optimized_smoothness_evens_the_active_cells_without_changing_the_output():
    cm = make("os", beta=0.5, momentum=0.0)
    x = level_centre(cm, 300)
    for k in (298, 302, 300, 297):       # uneven weights around level 300
        cm.output(level_centre(cm, k))
        cm.learn(float(k - 299))
    idx = list(cm.addresses(x))
    spread = np.ptp(cm.weights[idx])
    u_n = cm.output(x)
    cm.learn(u_n)                        # no error: only the smoothing term acts
    assert cm.output(x) == pytest.approx(u_n, abs=1e-12)
    assert np.ptp(cm.weights[idx]) == pytest.approx(0.5 * spread)


def test_unknown_learning_variant_is_a_usage_error_naming_it():
    with pytest.raises(UsageError, match="'fancy'.*plain, ca, os, ca-os"):
        make("fancy")


# --- the textbook CMAC-PID benchmark (Liu Jinkun's CMAC + PID concurrent control) --------------

DT = 1e-3


def _zoh_plant():
    """1770/(s² + 60 s + 1770) as x = [y, y'], discretized with a zero-order hold at 1 ms."""
    a = np.array([[0.0, 1.0], [-1770.0, -60.0]])
    b = np.array([0.0, 1770.0])
    aug = np.zeros((3, 3))
    aug[:2, :2], aug[:2, 2] = a * DT, b * DT
    expm, term = np.eye(3), np.eye(3)
    for k in range(1, 30):
        term = term @ aug / k
        expm = expm + term
    return expm[:2, :2], expm[:2, 2]


def _run(with_cmac, duration_s=3.0):
    ad, bd = _zoh_plant()
    pid = PID(kp=25.0, ki=0.0, kd=0.28, dt_s=DT, derivative_filter_hz=500.0,
              integral_limit_V=0.0, output_limit_V=10.0)
    cmac = CMAC(500, 5, 10**6, (-0.5, 0.5), eta=0.1, momentum=0.04, learning="plain")
    ctrl = CmacControl(pid, cmac, output_limit_V=10.0) if with_cmac else pid
    x = np.zeros(2)
    err, u_all, u_n = [], [], []
    for k in range(int(round(duration_s / DT))):
        r = 0.5 if math.sin(2 * math.pi * k * DT) >= 0.0 else -0.5   # 1 Hz square wave
        u = ctrl.step(AxisRef(r, 0.0, 0.0), AxisMeas(x[0], x[1]))
        err.append(r - x[0])
        u_all.append(u)
        u_n.append(ctrl.u_n if with_cmac else 0.0)
        x = ad @ x + bd * u
    return np.array(err), np.array(u_all), np.array(u_n)


def test_textbook_cmac_pid_benchmark_cmac_takes_over_and_beats_pid_alone():
    e_pid, _, _ = _run(with_cmac=False)
    e, u, u_n = _run(with_cmac=True)

    def share(a, b):
        s = slice(a, b)
        return np.mean(np.abs(u_n[s])) / np.mean(np.abs(u[s]))

    assert share(0, 50) < 0.75                  # at first the PID does the work
    assert share(400, 500) > 0.99               # by the end of the first half period, the CMAC
    assert share(2900, 3000) > 0.99
    # the first 50 ms at −0.5: with fresh cells (after the first switch) and after learning
    assert share(2500, 2550) > share(500, 550) + 0.03
    last = slice(2000, 3000)                    # the last period, after learning
    assert np.mean(np.abs(e[last])) < 0.7 * np.mean(np.abs(e_pid[last]))
    # PD alone keeps the steady error 0.5/(1 + kp) at each level; with the CMAC it vanishes.
    assert np.mean(np.abs(e_pid[2900:3000])) == pytest.approx(0.5 / 26, rel=1e-3)
    assert np.mean(np.abs(e[2900:3000])) < 1e-4
