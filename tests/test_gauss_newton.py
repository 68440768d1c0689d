"""The Gauss-Newton fast path stops where scipy's TRF stops, and hands over when it would not."""
import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy.optimize import least_squares

from ecompass.fit import gauss_newton, geometric, select
from ecompass.fit.fit3d import _fit_3d
from ecompass.fit.geometric import Priors, Problem
from ecompass.fit.simulate import Truth, attitudes_sphere, samples, soft_iron
from ecompass.fit.static import static_mask, unit_down


def _sphere_problem(seed, n=400, outliers=0.0):
    """Fit centre and radius of noisy points on a sphere: r_i = |x_i - c| - R."""
    rng = np.random.default_rng(seed)
    c = rng.normal(size=3) * 0.2
    u = rng.normal(size=(n, 3))
    u /= np.linalg.norm(u, axis=1)[:, None]
    x = c + 0.5 * u + rng.normal(size=(n, 3)) * 0.002
    bad = rng.random(n) < outliers
    x[bad] += rng.normal(size=(bad.sum(), 3)) * 0.2

    def fun(p):
        return (np.linalg.norm(x - p[:3], axis=1) - p[3]) / 0.002

    def jac(p):
        d = x - p[:3]
        nn = np.linalg.norm(d, axis=1)
        return np.column_stack([-d / nn[:, None], -np.ones(n)]) / 0.002

    p0 = np.concatenate([np.median(x, axis=0), [0.45]])
    return fun, jac, p0


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), robust=st.booleans())
def test_same_solution_as_scipy(seed, robust):
    fun, jac, p0 = _sphere_problem(seed, outliers=0.05 if robust else 0.0)
    loss = "huber" if robust else "linear"
    ref = least_squares(fun, p0, jac=jac, loss=loss, f_scale=2.0, method="trf", x_scale="jac")
    fast = gauss_newton.solve(fun, jac, p0, loss=loss, f_scale=2.0)
    if fast is None:          # scipy left the Gauss-Newton path: the caller runs scipy
        return
    x, status = fast
    if status == ref.status:
        np.testing.assert_allclose(x, ref.x, rtol=1e-9, atol=1e-12)
    else:
        _same_xtol_stop(x, status, ref)


def test_the_rounding_level_ftol_case_stops_where_scipy_stops():
    fun, jac, p0 = _sphere_problem(963)
    ref = least_squares(fun, p0, jac=jac, loss="linear", f_scale=2.0, method="trf", x_scale="jac")
    x, status = gauss_newton.solve(fun, jac, p0, loss="linear", f_scale=2.0)
    assert ref.status == 3
    _same_xtol_stop(x, status, ref)


def _same_xtol_stop(x, status, ref, xtol=1e-8):
    # Both stopped on a step below xtol (3), one also on ftol (4): the last step's cost change is at
    # rounding level, so whether ftol holds depends on the last bits of two nearly equal costs, and the
    # two solutions agree to the size of that last step (seed 963: 4 against scipy's 3, x 1.5e-10 apart
    # with the step bound at 6e-9), not to the 1e-9 relative of a same-status stop.
    assert {status, ref.status} == {3, 4}
    np.testing.assert_allclose(x, ref.x, rtol=0, atol=xtol * (xtol + np.linalg.norm(ref.x)))


def test_hands_over_off_the_gauss_newton_path():
    # A start far outside the trust region scipy would use: its first step is damped.
    fun, jac, p0 = _sphere_problem(3)
    assert gauss_newton.solve(fun, jac, p0 + np.array([40.0, -30.0, 25.0, 0.0])) is None
    # Undetermined parameters (a duplicated column) are left to scipy too.
    def jac2(p):
        j = jac(p[:4])
        return np.column_stack([j, j[:, :1]])
    assert gauss_newton.solve(lambda p: fun(p[:4]), jac2, np.concatenate([p0, [0.0]])) is None
    # Non-finite residuals at the start.
    assert gauss_newton.solve(lambda p: np.full(10, np.nan), lambda p: np.ones((10, 2)), np.zeros(2)) is None


def test_huber_loss_known_values():
    # scipy's documented Huber loss: rho(z) = z for z <= 1, 2 z**0.5 - 1 otherwise, z = (f / f_scale)**2,
    # the cost being f_scale**2 rho / 2 (and the derivatives with respect to z).
    f = np.array([-7.0, -2.0, -0.5, 0.0, 0.3, 2.0, 2.5, 40.0])
    z = (f / 2.0) ** 2
    out = z > 1
    rho = np.where(out, 2 * np.sqrt(z) - 1, z)
    with np.errstate(divide="ignore"):
        rho1 = np.where(out, 1 / np.sqrt(z), 1.0)
        rho2 = np.where(out, -0.5 * z ** -1.5, 0.0)
    mine = gauss_newton._huber(f, 2.0)
    np.testing.assert_allclose(mine[0], rho * 4.0, rtol=1e-15)
    np.testing.assert_allclose(mine[1], rho1, rtol=1e-15)
    np.testing.assert_allclose(mine[2], rho2 / 4.0, rtol=1e-15)
    assert gauss_newton._huber(f, 2.0, cost_only=True) == pytest.approx(0.5 * 4.0 * np.sum(rho), rel=1e-15)


def test_aligned_derivatives_match_central_differences():
    rng = np.random.default_rng(4)
    for model in ("none", "offset", "diagonal", "full"):
        spec = geometric.Spec(model, True)
        base = geometric.pack(rng.normal(size=3) * 0.1, np.eye(3) + 0.05 * rng.normal(size=(3, 3)), 0.8,
                              geometric.Spec(model))
        p = np.concatenate([base[:-1], rng.normal(size=3) * 0.03, base[-1:]])
        jb, jm, _ = geometric._aligned_derivatives(p, spec)

        def bm(q):
            b, m, _ = geometric.unpack(q, spec)
            return np.concatenate([b, m.ravel()])
        ref = geometric.central_difference(bm, p, 1e-6)
        np.testing.assert_allclose(np.vstack([jb, jm]), ref, atol=1e-7)


def test_held_out_refits_each_fold_once(monkeypatch):
    rng = np.random.default_rng(5)
    truth = Truth(np.array([0.08, -0.05, 0.12]), soft_iron(0.05, 5), np.eye(3), 0.5, 60.0)
    down, raw, _ = samples(attitudes_sphere(1500, rng), truth, rng, 0.002, 0.003)
    prob = Problem(raw, unit_down(down), static_mask(down, None))
    log = []
    fit, _, _ = _fit_3d(raw, prob, ("full",), "off", Priors(), log)
    calls = []
    real = select.refit
    monkeypatch.setattr(select, "refit", lambda *a, **k: calls.append(1) or real(*a, **k))
    first = select.held_out(prob, fit, fit.sigma1, fit.sigma2)
    assert len(calls) == select.FOLDS
    again = select.held_out(prob, fit, 2 * fit.sigma1, fit.sigma2)       # other scales: same refits
    assert len(calls) == select.FOLDS
    np.testing.assert_allclose(again.loss2, first.loss2)
    assert not np.allclose(again.loss1, first.loss1)
    other = select.held_out(prob.subset(np.arange(len(raw))), fit, fit.sigma1, fit.sigma2)
    assert len(calls) == 2 * select.FOLDS          # another problem is refitted
    np.testing.assert_allclose(other.total, first.total)
    # A copy with other inliers (as the never-worse-than-none check makes) is refitted, not served these.
    fewer = fit.inlier1.copy()
    fewer[::3] = False
    copy = dataclasses.replace(fit, inlier1=fewer)
    assert copy.refits == {}
    fresh = select.held_out(prob, copy, fit.sigma1, fit.sigma2)
    assert len(calls) == 3 * select.FOLDS
    assert not np.allclose(fresh.total, first.total)


@pytest.mark.parametrize("align", ["off", "on"])
def test_fit_mostly_takes_the_fast_path(monkeypatch, align):
    """On ordinary data nearly every solve stays on the Gauss-Newton path (scipy only for the rest)."""
    outcomes = []
    real = gauss_newton.solve

    def counted(*a, **k):
        out = real(*a, **k)
        outcomes.append(out is not None)
        return out
    monkeypatch.setattr(gauss_newton, "solve", counted)
    rng = np.random.default_rng(6)
    truth = Truth(np.array([0.08, -0.05, 0.12]), soft_iron(0.05, 6), np.eye(3), 0.5, 60.0)
    down, raw, _ = samples(attitudes_sphere(2000, rng), truth, rng, 0.002, 0.003, 0.05, (0.05, 1.0))
    from ecompass.fit import fit_calibration
    res = fit_calibration(down, raw, align=align)
    assert res.model == "full"
    assert len(outcomes) >= 20
    assert np.mean(outcomes) >= 0.9, outcomes


def test_a_copy_with_the_same_inlier_rows_reuses_the_refits(monkeypatch):
    # The never-worse-than-none check scores a copy with the inliers both fits keep: where these are
    # the fit's own (equal arrays, other objects), the refits handed over are used, bit for bit.
    from ecompass.fit.choice import _with_inliers
    rng = np.random.default_rng(7)
    truth = Truth(np.array([0.08, -0.05, 0.12]), soft_iron(0.05, 7), np.eye(3), 0.5, 60.0)
    down, raw, _ = samples(attitudes_sphere(1500, rng), truth, rng, 0.002, 0.003)
    prob = Problem(raw, unit_down(down), static_mask(down, None))
    fit, _, _ = _fit_3d(raw, prob, ("full",), "off", Priors(), [])
    first = select.held_out(prob, fit, fit.sigma1, fit.sigma2)
    calls = []
    real = select.refit
    monkeypatch.setattr(select, "refit", lambda *a, **k: calls.append(1) or real(*a, **k))
    same = _with_inliers(fit, fit.inlier1.copy(), fit.inlier2.copy())
    again = select.held_out(prob, same, fit.sigma1, fit.sigma2)
    assert calls == []
    assert np.array_equal(again.total, first.total) and again.dip_rms_deg == first.dip_rms_deg
    fewer = fit.inlier1.copy()
    fewer[::3] = False
    other = _with_inliers(fit, fewer, fit.inlier2 & fewer)
    select.held_out(prob, other, fit.sigma1, fit.sigma2)
    assert len(calls) == select.FOLDS                  # other rows: refitted
    assert fit.refits[(select.FOLDS, 0)][2] is fit.inlier1      # and the original's refits stay its own
    select.held_out(prob, fit, fit.sigma1, fit.sigma2)
    assert len(calls) == select.FOLDS


@pytest.mark.parametrize("model", ["none", "offset", "full"])
def test_refit_is_refine_on_the_subset(model):
    # The held-out refits gather their rows once and take the start's noise scales from the whole
    # problem's residuals: the same parameters as refine on the gathered subset, bit for bit.
    rng = np.random.default_rng(9)
    truth = Truth(np.array([0.08, -0.05, 0.12]), soft_iron(0.05, 9), np.eye(3), 0.5, 60.0)
    down, raw, _ = samples(attitudes_sphere(1200, rng), truth, rng, 0.002, 0.003, 0.05, (0.05, 1.0))
    prob = Problem(raw, unit_down(down), static_mask(down, None))
    spec = geometric.Spec(model)
    p0 = geometric.pack(truth.offset * 0.9, np.linalg.inv(truth.matrix) / 0.5 * 1.01, 0.85, spec)
    keep = rng.random(len(raw)) < 0.8
    dip_keep = keep & prob.use_dip & (rng.random(len(raw)) < 0.9)
    rows, dip_rows = np.flatnonzero(keep), np.flatnonzero(dip_keep)
    sub = Problem(raw[keep], prob.down[keep], dip_keep[keep])
    want = geometric.refine(sub, spec, p0, robust=False, max_nfev=50, params_only=True)
    start = geometric.residual_parts(p0, spec, prob)
    for s in (start, None):
        got = geometric.refit(prob, rows, dip_rows, spec, p0, max_nfev=50, start=s)
        assert got.tobytes() == want.tobytes()


def test_residual_parts_on_a_problem_reused_are_those_of_a_fresh_one():
    rng = np.random.default_rng(10)
    truth = Truth(np.array([0.08, -0.05, 0.12]), soft_iron(0.05, 10), np.eye(3), 0.5, 60.0)
    down, raw, _ = samples(attitudes_sphere(500, rng), truth, rng, 0.002, 0.003, 0.05, (0.05, 1.0))
    prob = Problem(raw, unit_down(down), rng.random(len(raw)) < 0.8)
    spec = geometric.Spec("full")
    for scale in (1.0, 1.1):
        p = geometric.pack(truth.offset, np.linalg.inv(truth.matrix) * scale, 0.85, spec)
        a = geometric.residual_parts(p, spec, prob)                    # the second time from its kept rows
        b = geometric.residual_parts(p, spec, Problem(raw, prob.down, prob.use_dip))
        assert all(x.tobytes() == y.tobytes() for x, y in zip(a, b))


def test_kept_heading_sensitivities_give_the_same_uncertainty():
    # heading_uncertainty keeps a fit's sensitivities (both tilts from one set of perturbed
    # calibrations): the same numbers as each tilt's own expected_heading_error.
    from ecompass.fit.uncertainty import expected_heading_error, heading_sensitivities, heading_sensitivity
    rng = np.random.default_rng(11)
    truth = Truth(np.array([0.08, -0.05, 0.12]), soft_iron(0.05, 11), np.eye(3), 0.5, 60.0)
    down, raw, _ = samples(attitudes_sphere(800, rng), truth, rng, 0.002, 0.003)
    prob = Problem(raw, unit_down(down), static_mask(down, None))
    for align in ("off", "on"):
        fit, _, _ = _fit_3d(raw, prob, ("full",), align, Priors(), [])
        both = heading_sensitivities(fit.p, fit.spec, (0.0, 30.0))
        for t, s in zip((0.0, 30.0), both):
            assert s.tobytes() == heading_sensitivity(fit.p, fit.spec, t).tobytes()
        for infl in (1.0, 1.0, 2.5):            # the second call from the kept sensitivities
            want = tuple(expected_heading_error(fit.p, fit.spec, fit.cov * infl, t) for t in (0.0, 30.0))
            assert select.heading_uncertainty(fit, infl) == want
        assert len(fit.sensitivity) == 1
