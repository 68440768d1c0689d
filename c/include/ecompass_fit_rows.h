/*
 * ecompass fit kernel: the residuals of the geometric calibration fit and
 * their Jacobian in one pass over the samples (float64, for hosts; the
 * Python package loads it through ctypes, see ecompass.fit.rows_kernel). Not
 * part of the firmware library.
 *
 * For each sample, x = m - b and c = M x (b the offset, Gauss; M row-major,
 * 1/Gauss), n = |c|:
 *   r1 = ((n - 1) / g) / s1                               (all n1 rows)
 *   r2 = (asin(clip(d . c / n)) - delta) / w              (n2 rows, d unit gravity)
 * with the clip at +/-(1 - 1e-9). The Jacobian follows
 * ecompass.fit.geometric._scaled_rows: dM/dp and db/dp are given as dense
 * (9, P) and (3, P) row-major matrices (only their non-zero entries are
 * used), dg/dp and dw/dp as P-vectors; the last parameter is delta.
 *
 * The arithmetic is that of the numpy code, term by term, but a 3-term dot
 * product is summed left to right here (BLAS and einsum may sum otherwise),
 * so the numbers agree to rounding, not bit for bit.
 */
#ifndef ECOMPASS_FIT_ROWS_H
#define ECOMPASS_FIT_ROWS_H

#include <stddef.h>

#ifdef __cplusplus
extern "C" {
#endif

/* Most parameters the Jacobian takes (the richest model has 13). */
#define ECOMPASS_FIT_MAX_PARAMS 32

/* coef: b (3), M (9, row-major), delta, g, s1, w: 16 doubles.
 * mag1 (n1 x 3), mag2 and down2 (n2 x 3): contiguous rows.
 * Writes r1 (n1, scaled by s1) and t2 = clip(d . c / n) (n2): the caller
 * takes r2 = asin(t2) - delta (numpy's vectorised asin, many times faster
 * than a scalar libm call per sample). */
void ecompass_fit_residuals(size_t n1, const double *mag1, size_t n2, const double *mag2, const double *down2,
                            const double *coef, double *r1, double *t2);

/* The Jacobian of (r1 / s1, r2 / w), (n1 + n2) x np, into jac column by column
 * (column-major: parameter j of row i at jac[j * (n1 + n2) + i]).
 * deriv: dM/dp (9 x np), db/dp (3 x np), dg/dp (np), dw/dp (np), row-major.
 * r2: the unscaled dip residuals asin(t2) - delta (n2).
 * Returns 0, or -1 when np is 0 or above ECOMPASS_FIT_MAX_PARAMS (nothing written). */
int ecompass_fit_jacobian(size_t n1, const double *mag1, size_t n2, const double *mag2, const double *down2,
                          const double *coef, size_t np, const double *deriv, const double *r2, double *jac);

#ifdef __cplusplus
}
#endif

#endif /* ECOMPASS_FIT_ROWS_H */
