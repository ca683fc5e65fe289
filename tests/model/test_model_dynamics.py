"""GimbalDynamics: the Newton–Euler recursion against physics and against the paper's eqs. 11–18."""

import itertools

import numpy as np
import pytest

from arssp_hil.model import GimbalDynamics

SIM = dict(roll=(0.030, 0.040, 0.050), pitch=(0.020, 0.015, 0.020), azimuth=(0.065, 0.055, 0.045))
RANGE = np.radians([10.0, 10.0, 30.0])


@pytest.fixture
def dyn():
    return GimbalDynamics(**SIM)


def test_mass_matrix_at_zero_angles_is_the_spec_diagonal(dyn):
    (jrx, jry, jrz), (jpx, jpy, jpz), (jyx, jyy, jyz) = SIM.values()
    np.testing.assert_allclose(dyn.mass_matrix(np.zeros(3)),
                               np.diag([jry + jpy + jyy, jpx + jyx, jyz]), atol=1e-17)


def test_mass_matrix_symmetric_positive_definite_over_the_range(dyn):
    grid = [np.linspace(-r, r, 7) for r in RANGE]
    rng = np.random.default_rng(5)
    thetas = list(itertools.product(*grid)) + list(rng.uniform(-1, 1, (200, 3)) * RANGE)
    for theta in thetas:
        m = dyn.mass_matrix(theta)
        np.testing.assert_allclose(m, m.T, atol=1e-16)
        assert np.linalg.eigvalsh(m).min() > 0.01


def test_mass_matrix_is_inverse_minus_bias_at_any_rates(dyn):
    rng = np.random.default_rng(2)
    for _ in range(50):
        theta, qd, wb, wbd = rng.uniform(-1, 1, 3) * RANGE, *rng.normal(0, 2, (3, 3))
        h = dyn.bias(theta, qd, wb, wbd)
        cols = [dyn.inverse(theta, qd, e, wb, wbd) - h for e in np.eye(3)]
        np.testing.assert_allclose(np.column_stack(cols), dyn.mass_matrix(theta), atol=1e-15)


def test_inverse_and_forward_undo_each_other(dyn):
    rng = np.random.default_rng(9)
    for _ in range(200):
        theta, qd, qdd, wb, wbd = rng.uniform(-1, 1, 3) * RANGE * 3, *rng.normal(0, 3, (4, 3))
        torque = dyn.inverse(theta, qd, qdd, wb, wbd)
        np.testing.assert_allclose(dyn.forward(theta, qd, torque, wb, wbd), qdd, atol=1e-11)
        back = dyn.inverse(theta, qd, dyn.forward(theta, qd, qdd, wb, wbd), wb, wbd)
        np.testing.assert_allclose(back, qdd, atol=1e-12)


def test_power_balance_with_base_still(dyn):
    """d/dt KE = T·θ' (the recursion and kinetic_energy describe the same bodies)."""
    rng = np.random.default_rng(4)
    z = np.zeros(3)
    for _ in range(20):
        theta, qd, torque = rng.uniform(-1, 1, 3) * RANGE, rng.normal(0, 1, 3), rng.normal(0, 1, 3)
        qdd = dyn.forward(theta, qd, torque, z, z)
        eps = 1e-6
        ke = [dyn.kinetic_energy(theta + s * eps * qd + 0.5 * eps**2 * qdd, qd + s * eps * qdd, z)
              for s in (1, -1)]
        assert (ke[0] - ke[1]) / (2 * eps) == pytest.approx(torque @ qd, rel=1e-6, abs=1e-12)


def test_bad_inertia_is_refused():
    from arssp_hil.errors import UsageError
    with pytest.raises(UsageError, match="pitch inertia"):
        GimbalDynamics(roll=(1, 1, 1), pitch=(1, 0, 1), azimuth=(1, 1, 1))


# --- the small-angle coupling terms of eqs. 13–18 ------------------------------------------------
# Distinct moments, and a symmetric camera Jyx = Jyy (the paper: "we made the frame symmetric").
J = dict(Jrx=0.031, Jry=0.043, Jrz=0.057, Jpx=0.021, Jpy=0.017, Jpz=0.023, Jyx=0.053, Jyy=0.053,
         Jyz=0.041)
Z = np.zeros(3)
E = np.eye(3)
R, P, Y = 0, 1, 2


def _dyn(j):
    return GimbalDynamics(roll=(j["Jrx"], j["Jry"], j["Jrz"]), pitch=(j["Jpx"], j["Jpy"], j["Jpz"]),
                          azimuth=(j["Jyx"], j["Jyy"], j["Jyz"]))


def _c(expr, j=J):
    return eval(expr, {}, dict(j))


def _coef(d, axis, kind, a=None, b=None):
    """Coefficient of one small-angle term in h (or M) at zero angles, exactly for polynomial parts."""
    h = lambda th=Z, qd=Z, wb=Z, wbd=Z: d.bias(th, qd, wb, wbd)[axis]   # noqa: E731
    eps = 1e-6
    if kind == "wbd":                     # linear in ω_b'
        return h(wbd=E[a])
    if kind == "qd_wb":                   # bilinear θ'_a ω_b,b
        return h(qd=E[a], wb=E[b]) - h(qd=E[a]) - h(wb=E[b])
    if kind == "qd_qd":                   # bilinear θ'_a θ'_b (a != b)
        return h(qd=E[a] + E[b]) - h(qd=E[a]) - h(qd=E[b])
    if kind == "wb_wb":
        return h(wb=E[a] + E[b]) - h(wb=E[a]) - h(wb=E[b])
    if kind == "qd2_thp":                 # θ'_a² θp
        return (h(th=eps * E[P], qd=E[a]) - h(th=-eps * E[P], qd=E[a])) / (2 * eps)
    if kind == "thp_qdd":                 # θp θ''_a
        return (d.mass_matrix(eps * E[P])[axis, a] - d.mass_matrix(-eps * E[P])[axis, a]) / (2 * eps)
    raise AssertionError(kind)


# (paper term, axis, kind, a, b, printed coefficient)
AGREE = [
    ("eq. 14 T_pb: (Jyz−Jyy+Jrz−Jry−Jyx−Jpx)·θ̇r ω_bz, Jr→Jp", P, "qd_wb", R, 2,
     "Jyz-Jyy+Jpz-Jpy-Jyx-Jpx"),
    ("eq. 14 T_pb: Jyz·θ̇y ω_by", P, "qd_wb", Y, 1, "Jyz"),
    ("eq. 14 T_pb: (Jyz−Jyy+Jrz−Jry)·ω_by ω_bz, Jr→Jp", P, "wb_wb", 1, 2, "Jyz-Jyy+Jpz-Jpy"),
    ("eq. 13 T_p(r/y): Jyz·θ̇y θ̇r", P, "qd_qd", Y, R, "Jyz"),
    ("eq. 13 T_p(r/y): (Jyz−Jyy+Jrz−Jry)·θ̇r² θp, Jr→Jp", P, "qd2_thp", R, None,
     "Jyz-Jyy+Jpz-Jpy"),
    ("eq. 15 T_r(p/y): Jyz·θp θ̈y", R, "thp_qdd", Y, None, "Jyz"),
    ("eq. 16 T_rb: (Jyx+Jpy+Jry)·ω̇_by (recursion: Jyy; equal here; eq. 12 prints Jyz)", R, "wbd",
     1, None, "Jyx+Jpy+Jry"),
    ("eq. 18 T_yb: Jyz·ω̇_bz", Y, "wbd", 2, None, "Jyz"),
    ("eq. 18 T_yb: Jyz·θ̇p ω_by", Y, "qd_wb", P, 1, "Jyz"),
    ("eq. 18 T_yb: Jyz·θ̇r ω_bx", Y, "qd_wb", R, 0, "Jyz"),
    ("eq. 17 T_y(p/r): Jyz·θp θ̈r", Y, "thp_qdd", R, None, "Jyz"),
    ("eq. 17 T_y(p/r): Jyz·θ̇p θ̇r", Y, "qd_qd", P, R, "Jyz"),
]

# (paper term, axis, kind, a, b, printed coefficient, what the recursion gives)
DISAGREE = [
    ("eq. 14 T_pb: (Jyz+Jpx)·ω̇_bx — typo Jyz for Jyx (eq. 12's own θ̈p term is Jyx+Jpx)",
     P, "wbd", 0, None, "Jyz+Jpx", "Jyx+Jpx"),
    ("eq. 16 T_rb: (Jyx+Jpy−Jyz−Jpz)·θ̇p ω_bz — misses Jpx+Jyy",
     R, "qd_wb", P, 2, "Jyx+Jpy-Jyz-Jpz", "Jyx+Jpy-Jyz-Jpz+Jpx+Jyy"),
    ("eq. 16 T_rb: Jyx·θ̇y ω_bx — the recursion gives Jyx−Jyy−Jyz (= −Jyz here)",
     R, "qd_wb", Y, 0, "Jyx", "Jyx-Jyy-Jyz"),
    ("eq. 16 T_rb: (Jpz+Jrz−Jpx−Jrx)·ω_bx ω_bz — misses the azimuth frame's Jyz−Jyx",
     R, "wb_wb", 0, 2, "Jpz+Jrz-Jpx-Jrx", "Jpz+Jrz-Jpx-Jrx+Jyz-Jyx"),
    ("eq. 15 T_r(p/y): Jyx·θ̇p θ̇y — the recursion gives Jyx−Jyy−Jyz",
     R, "qd_qd", P, Y, "Jyx", "Jyx-Jyy-Jyz"),
]


@pytest.mark.parametrize("term, axis, kind, a, b, printed", AGREE, ids=[t[0] for t in AGREE])
def test_printed_coupling_terms_agree_with_the_recursion_up_to_sign(term, axis, kind, a, b, printed):
    got = _coef(_dyn(J), axis, kind, a, b)
    assert abs(got) == pytest.approx(abs(_c(printed)), rel=1e-6), term


@pytest.mark.parametrize("term, axis, kind, a, b, printed, recursion", DISAGREE,
                         ids=[t[0][:40] for t in DISAGREE])
def test_inconsistent_printed_terms_are_documented(term, axis, kind, a, b, printed, recursion):
    """The recursion's coefficient is the corrected one, and the printed one really differs."""
    got = _coef(_dyn(J), axis, kind, a, b)
    assert abs(got) == pytest.approx(abs(_c(recursion)), rel=1e-6), term
    assert abs(abs(got) - abs(_c(printed))) > 1e-3, term


def test_asymmetric_camera_adds_terms_the_paper_drops():
    """With Jyx ≠ Jyy the azimuth feels (Jyy−Jyx) ω_bx ω_by and Jyz·θ̇r ω_bx becomes Jyz+Jyy−Jyx."""
    j = dict(J, Jyx=0.067)
    d = _dyn(j)
    assert abs(_coef(d, Y, "wb_wb", 0, 1)) == pytest.approx(abs(_c("Jyy-Jyx", j)), rel=1e-9)
    assert abs(_coef(d, Y, "qd_wb", R, 0)) == pytest.approx(_c("Jyz+Jyy-Jyx", j), rel=1e-9)
    assert _coef(d, R, "wbd", 1) == pytest.approx(_c("Jyy+Jpy+Jry", j), rel=1e-12)   # not Jyx
