"""The compiled residuals and Jacobian of the geometric fit (c/host/fit_rows.c) against the numpy code."""
import os

import numpy as np
import pytest
from hypothesis import example, given, settings, strategies as st

from ecompass import compiled
from ecompass.fit import geometric as G, rows_kernel
from ecompass.fit.simulate import Truth, attitudes_sphere, samples, soft_iron
from ecompass.fit.static import unit_down

pytestmark = pytest.mark.skipif(not rows_kernel.available(), reason="the compiled fit kernel is not built")

SOURCE = os.path.join(os.path.dirname(__file__), "..", "c", "host", "fit_rows.c")


def _level(rng):
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    return q * np.sign(np.linalg.det(q))


def _specs(rng):
    lev = _level(rng)
    return ([G.Spec(m, a) for m in ("none", "offset", "diagonal", "full") for a in (False, True)]
            + [G.Spec("2d", level=lev), G.Spec("2d", level=lev, bz=0.1), G.Spec("2d", level=lev, soft2d=False)])


def _problem(seed, n=600):
    rng = np.random.default_rng(seed)
    truth = Truth(np.array([0.08, -0.05, 0.12]), soft_iron(0.05, seed), np.eye(3), 0.5, 60.0)
    down, raw, _ = samples(attitudes_sphere(n, rng), truth, rng, 0.002, 0.003)
    return G.Problem(raw, unit_down(down), rng.random(n) < 0.6), rng


def _params(spec, rng):
    p = G.pack(rng.normal(size=3) * 0.1, 2 * np.eye(3) + 0.1 * rng.normal(size=(3, 3)), 0.9, spec)
    if spec.align:
        p[-4:-1] = rng.normal(size=3) * 0.03
    return p


def _numpy(fn, *args):
    saved = compiled._lib
    compiled._lib = None
    try:
        return fn(*args)
    finally:
        compiled._lib = saved


def _scaled(p, spec, prob, rows1, rows2, s1, sa):
    return G._scaled_rows(p, spec, G._Rows(prob, rows1, rows2), s1, sa, want_jac=True)


def test_the_fit_kernel_is_built():
    if os.environ.get("ECOMPASS_NO_COMPILED", "") not in ("", "0"):
        pytest.skip("ECOMPASS_NO_COMPILED is set")
    lib = compiled.library_path()
    if lib is not None and os.path.getmtime(lib) < os.path.getmtime(SOURCE):
        pytest.skip("the installed kernels were built before c/host/fit_rows.c: reinstall (pip install -e .)")
    assert rows_kernel.available()


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 10_000), s1=st.floats(1e-4, 1e-1), sa=st.floats(1e-4, 1e-1))
@example(seed=1121, s1=0.0625, sa=0.0625)   # a dip row with asin's argument 1 - 4.4e-7 (see below)
def test_same_residuals_and_jacobian_as_numpy(seed, s1, sa):
    prob, rng = _problem(seed)
    rows1 = np.flatnonzero(rng.random(len(prob.mag)) < 0.9)
    rows2 = np.intersect1d(rows1, np.flatnonzero(prob.use_dip))
    for spec in _specs(rng):
        p = _params(spec, rng)
        r, j = _scaled(p, spec, prob, rows1, rows2, s1, sa)
        rn, jn = _numpy(_scaled, p, spec, prob, rows1, rows2, s1, sa)
        np.testing.assert_allclose(r, rn, rtol=1e-12, atol=1e-12 * np.abs(rn).max())
        # Column by column, relative to the column's size (a column may be zero but for rounding).
        # The linear models' columns are a product or a sum of two (then scaled, less the gain
        # term, which may cancel to 1e-13 of the column); the others sum nine terms
        # of dM/dp (by differences for 2d), which cancel down to 1e-11 of the column.
        err = np.abs(j - jn) / (np.abs(jn).max(axis=0) + 1e-300)
        a1, a2 = G.residual_parts(p, spec, prob)
        tol = np.full(len(r), 1e-11 if spec.model != "2d" and not spec.align else 1e-9)
        if spec.model != "2d":
            # A dip row's derivative carries 1/sqrt(1 - x^2) (x = asin's argument), whose rounding
            # is eps / (1 - x^2) relative: near a dip of 90 deg the two codes' orders of operations
            # part by more than 1e-11 (1.3e-10 at 1 - x^2 = 8.7e-7), so such rows get 1e-4 / (1 - x^2).
            x = np.sin(a2[rows2] + p[-1])
            tol[len(rows1):] *= np.maximum(1.0, 1e-4 / np.maximum(1.0 - x * x, 1e-300))
        assert np.all(err.max(axis=1) < tol), (spec.name(), err.max(axis=0))
        r_only = G._scaled_rows(p, spec, G._Rows(prob, rows1, rows2), s1, sa)
        np.testing.assert_array_equal(r_only, r)
        b1, b2 = _numpy(G.residual_parts, p, spec, prob)
        np.testing.assert_allclose(a1, b1, rtol=1e-12, atol=1e-14)
        np.testing.assert_array_equal(np.isnan(a2), np.isnan(b2))
        np.testing.assert_allclose(a2, b2, rtol=1e-12, atol=1e-14)


def test_jacobian_matches_central_differences_of_the_residuals():
    prob, rng = _problem(3, 300)
    rows1 = np.arange(len(prob.mag))
    rows2 = np.flatnonzero(prob.use_dip)
    for spec in _specs(rng):
        p = _params(spec, rng)
        sub = G._Rows(prob, rows1, rows2)
        _, j = G._scaled_rows(p, spec, sub, 0.003, 0.002, want_jac=True)
        ref = np.zeros_like(j)
        for k in range(len(p)):
            h = 1e-6 * max(1.0, abs(p[k]))
            up, dn = p.copy(), p.copy()
            up[k] += h
            dn[k] -= h
            ref[:, k] = (G._scaled_rows(up, spec, sub, 0.003, 0.002) - G._scaled_rows(dn, spec, sub, 0.003, 0.002)) / (2 * h)
        np.testing.assert_allclose(j, ref, rtol=1e-5, atol=1e-5 * np.abs(ref).max())


def test_known_values_of_one_sample():
    # M = 2 I, b = (0.1, 0, 0), m = (0.6, 0, 0): c = (1, 0, 0), |c| = 1, so r1 = 0; down along
    # z: the dip sine is 0, r2 = -delta. With g = 2, s1 = 0.5: dr1/db_x = -(u^T M)_x / (g s1) = -2.
    spec = G.Spec("offset")
    p = np.array([0.1, 0.0, 0.0, 2.0, 0.25])
    prob = G.Problem(np.array([[0.6, 0.0, 0.0]]), np.array([[0.0, 0.0, 1.0]]), np.array([True]))
    r, j = G._scaled_rows(p, spec, G._Rows(prob, [0], [0]), 0.5, 0.0, want_jac=True)
    w = 0.5 * 2.0                      # sqrt(sa^2 + (s1 g)^2)
    np.testing.assert_allclose(r, [0.0, -0.25 / w], atol=1e-15)
    np.testing.assert_allclose(j[0, :3], [-2.0, 0.0, 0.0], atol=1e-15)


def test_a_zero_field_gives_nan_as_numpy_does():
    spec = G.Spec("full")
    p = G.pack(np.array([0.1, 0.2, 0.3]), np.eye(3), 0.5, spec)
    mag = np.array([[0.1, 0.2, 0.3], [0.5, 0.2, 0.3]])       # the first is the offset itself
    prob = G.Problem(mag, np.array([[0.0, 0.0, 1.0]] * 2), np.array([True, True]))
    r, j = _scaled(p, spec, prob, [0, 1], [0, 1], 0.01, 0.01)
    rn, jn = _numpy(_scaled, p, spec, prob, [0, 1], [0, 1], 0.01, 0.01)
    np.testing.assert_array_equal(np.isnan(r), np.isnan(rn))
    assert np.isnan(r[2]) and np.isfinite(r[[0, 1, 3]]).all()
    np.testing.assert_allclose(r[[0, 1, 3]], rn[[0, 1, 3]], rtol=1e-13)


def test_too_many_parameters_is_refused():
    rows = rows_kernel.Rows(np.ones((2, 3)), np.ones((0, 3)), np.ones((0, 3)))
    k = rows_kernel.MAX_PARAMS + 1
    z = np.zeros((12, k))
    with pytest.raises(ValueError):
        rows.jacobian(np.zeros(3), np.eye(3), 0.0, 1.0, 1.0, 1.0, np.zeros(0), z[:3], z[3:], np.zeros(k), np.zeros(k))
