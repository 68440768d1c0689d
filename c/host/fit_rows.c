/*
 * Residuals and Jacobian of the geometric calibration fit (see
 * include/ecompass_fit_rows.h; called from ecompass.fit.rows_kernel).
 *
 * numpy builds them from some forty whole-array passes with temporaries;
 * on the few thousand thinned samples of a fit that overhead, not the
 * arithmetic, was most of the fit's time. Here the samples go in blocks
 * that stay in the L1 cache: one pass makes each sample's field direction
 * and gradient, then each Jacobian column is a short loop over the block
 * that the compiler vectorises (built for AVX2 and AVX-512 too where
 * supported, the best chosen at load time; IEEE operations, so the same
 * numbers on every variant).
 */
#include <math.h>

#include "ecompass_clones.h"
#include "ecompass_fit_rows.h"

/* Clip of the dip sine inside asin: ecompass.fit.geometric._XMAX. */
#define XMAX (1.0 - 1e-9)
/* c = M x of sample i of a block's columns x0, x1, x2, and n = |c| (a macro, so the loops stay
 * vectorisable; the same operations in the same order everywhere). */
#define FIELD_ROW(i)                                                       \
    const double c0 = x0[i] * m[0] + x1[i] * m[1] + x2[i] * m[2];          \
    const double c1 = x0[i] * m[3] + x1[i] * m[4] + x2[i] * m[5];          \
    const double c2 = x0[i] * m[6] + x1[i] * m[7] + x2[i] * m[8];          \
    const double n = sqrt(c0 * c0 + c1 * c1 + c2 * c2)
/* Samples per block (7 columns of doubles: 14 KB). */
#define BLOCK 256

/* np.clip: NaN stays NaN (the comparisons are false). */
static double clip(double v)
{
    return v > XMAX ? XMAX : (v < -XMAX ? -XMAX : v);
}

/* One block of samples as columns: x = m - b, and the dip part's gravity. */
typedef struct {
    double x[3][BLOCK], d[3][BLOCK];
} xblock;

static void block_rows(size_t k, const double *v, const double *b, double (*out)[BLOCK])
{
    for (size_t i = 0; i < k; i++) {
        for (int a = 0; a < 3; a++) {
            out[a][i] = v[3 * i + (size_t)a] - b[a];
        }
    }
}

ECOMPASS_CLONES
static void block_r1(size_t k, const xblock *bl, const double *m, double g, double s1, double *restrict r1)
{
    const double *restrict x0 = bl->x[0], *restrict x1 = bl->x[1], *restrict x2 = bl->x[2];
    for (size_t i = 0; i < k; i++) {
        FIELD_ROW(i);
        r1[i] = ((n - 1.0) / g) / s1;
    }
}

ECOMPASS_CLONES
static void block_t2(size_t k, const xblock *bl, const double *m, double *restrict t2)
{
    const double *restrict x0 = bl->x[0], *restrict x1 = bl->x[1], *restrict x2 = bl->x[2];
    const double *restrict d0 = bl->d[0], *restrict d1 = bl->d[1], *restrict d2 = bl->d[2];
    for (size_t i = 0; i < k; i++) {
        FIELD_ROW(i);
        t2[i] = clip((d0[i] * c0 + d1[i] * c1 + d2[i] * c2) / n);
    }
}

void ecompass_fit_residuals(size_t n1, const double *mag1, size_t n2, const double *mag2, const double *down2,
                            const double *coef, double *r1, double *t2)
{
    const double *b = coef, *m = coef + 3;
    const double g = coef[13], s1 = coef[14];
    static const double zero[3] = {0.0, 0.0, 0.0};
    xblock bl;
    for (size_t i0 = 0; i0 < n1; i0 += BLOCK) {
        const size_t k = n1 - i0 < BLOCK ? n1 - i0 : BLOCK;
        block_rows(k, mag1 + 3 * i0, b, bl.x);
        block_r1(k, &bl, m, g, s1, r1 + i0);
    }
    for (size_t i0 = 0; i0 < n2; i0 += BLOCK) {
        const size_t k = n2 - i0 < BLOCK ? n2 - i0 : BLOCK;
        block_rows(k, mag2 + 3 * i0, b, bl.x);
        block_rows(k, down2 + 3 * i0, zero, bl.d);
        block_t2(k, &bl, m, t2 + i0);
    }
}

/* The non-zero entries of [dM/dp; db/dp] (12 x np), column by column. */
typedef struct {
    size_t start[ECOMPASS_FIT_MAX_PARAMS + 1];
    int k[12 * ECOMPASS_FIT_MAX_PARAMS];
    double v[12 * ECOMPASS_FIT_MAX_PARAMS];
} columns;

static void nonzero_columns(size_t np, const double *jmb, columns *c)
{
    size_t t = 0;
    for (size_t j = 0; j < np; j++) {
        c->start[j] = t;
        for (int k = 0; k < 12; k++) {
            const double v = jmb[(size_t)k * np + j];
            if (v != 0.0) {
                c->k[t] = k;
                c->v[t] = v;
                t++;
            }
        }
    }
    c->start[np] = t;
}

/* One block's field gradient gv (3 columns), x = m - b (3 columns) and the gain-term factor q. */
typedef struct {
    double gv[3][BLOCK], x[3][BLOCK], q[BLOCK];
} block;

/*
 * The Jacobian columns of one block of k samples, col[j * stride + i]: numpy's
 *   (dm @ jm - (gv @ m) @ jb) * scale - q dvec      (dm = gv x^T, row by row)
 * summing only the non-zero entries of jm and jb in their order (a column of a
 * linear model has one or two; the others are exact zeros), and, for the dip
 * part, d(-delta)/d delta = -1 on the last column before the scaling.
 */
ECOMPASS_CLONES
static void block_columns(size_t k, const block *bl, const columns *cols, const double *m, size_t np,
                          double scale, const double *dvec, int dip, double *col, size_t stride)
{
    for (size_t j = 0; j < np; j++) {
        double *restrict o = col + j * stride;
        for (size_t i = 0; i < k; i++) {
            o[i] = 0.0;
        }
        for (size_t t = cols->start[j]; t < cols->start[j + 1]; t++) {
            const int e = cols->k[t];
            const double v = cols->v[t];
            if (e < 9) {
                const double *restrict ga = bl->gv[e / 3], *restrict xb = bl->x[e % 3];
                for (size_t i = 0; i < k; i++) {
                    o[i] += (ga[i] * xb[i]) * v;
                }
            } else {
                const double m0 = m[e - 9], m1 = m[3 + e - 9], m2 = m[6 + e - 9];
                const double *restrict g0 = bl->gv[0], *restrict g1 = bl->gv[1], *restrict g2 = bl->gv[2];
                for (size_t i = 0; i < k; i++) {
                    o[i] += -(g0[i] * m0 + g1[i] * m1 + g2[i] * m2) * v;
                }
            }
        }
        if (dip && j == np - 1) {
            for (size_t i = 0; i < k; i++) {
                o[i] -= 1.0;
            }
        }
        /* Only M's parameters change the gain (dvec is 0 elsewhere, and q may be huge). */
        const double dj = dvec[j];
        if (dj != 0.0) {
            const double *restrict q = bl->q;
            for (size_t i = 0; i < k; i++) {
                o[i] = o[i] * scale - q[i] * dj;
            }
        } else {
            for (size_t i = 0; i < k; i++) {
                o[i] *= scale;
            }
        }
    }
}

/* The magnitude part's gradient u = c / |c| (c = M x; |c| taken as 1 where it is 0) and q. */
ECOMPASS_CLONES
static void block_magnitude(size_t k, const double *m, double gg1, block *bl)
{
    const double *restrict x0 = bl->x[0], *restrict x1 = bl->x[1], *restrict x2 = bl->x[2];
    for (size_t i = 0; i < k; i++) {
        FIELD_ROW(i);
        const double nn = n > 0 ? n : 1.0;
        bl->gv[0][i] = c0 / nn;
        bl->gv[1][i] = c1 / nn;
        bl->gv[2][i] = c2 / nn;
        bl->q[i] = (nn - 1.0) / gg1;
    }
}

/* The dip part's gradient (d - (d.u) u) / (|c| sqrt(1 - (d.u)^2)) and q = r2 / w^2. */
ECOMPASS_CLONES
static void block_dip(size_t k, const double *m, const double *down, const double *r2, double ww, block *bl)
{
    const double *restrict x0 = bl->x[0], *restrict x1 = bl->x[1], *restrict x2 = bl->x[2];
    for (size_t i = 0; i < k; i++) {
        FIELD_ROW(i);
        const double nn = n > 0 ? n : 1.0;
        const double u0 = c0 / nn, u1 = c1 / nn, u2 = c2 / nn;
        const double d0 = down[3 * i], d1 = down[3 * i + 1], d2 = down[3 * i + 2];
        const double dd = clip(d0 * u0 + d1 * u1 + d2 * u2);
        const double den = nn * sqrt(1.0 - dd * dd);
        bl->gv[0][i] = (d0 - dd * u0) / den;
        bl->gv[1][i] = (d1 - dd * u1) / den;
        bl->gv[2][i] = (d2 - dd * u2) / den;
        bl->q[i] = r2[i] / ww;
    }
}

int ecompass_fit_jacobian(size_t n1, const double *mag1, size_t n2, const double *mag2, const double *down2,
                          const double *coef, size_t np, const double *deriv, const double *r2, double *jac)
{
    if (np == 0 || np > ECOMPASS_FIT_MAX_PARAMS) {
        return -1;
    }
    const double *b = coef, *m = coef + 3;
    const double g = coef[13], s1 = coef[14], w = coef[15];
    const double *dg = deriv + 12 * np, *dw = deriv + 13 * np;
    columns cols;
    nonzero_columns(np, deriv, &cols);
    const double a1 = 1.0 / (g * s1), gg1 = g * g * s1, a2 = 1.0 / w, ww = w * w;
    const size_t rows = n1 + n2;
    block bl;
    for (size_t i0 = 0; i0 < n1; i0 += BLOCK) {
        const size_t k = n1 - i0 < BLOCK ? n1 - i0 : BLOCK;
        block_rows(k, mag1 + 3 * i0, b, bl.x);
        block_magnitude(k, m, gg1, &bl);
        block_columns(k, &bl, &cols, m, np, a1, dg, 0, jac + i0, rows);
    }
    for (size_t i0 = 0; i0 < n2; i0 += BLOCK) {
        const size_t k = n2 - i0 < BLOCK ? n2 - i0 : BLOCK;
        block_rows(k, mag2 + 3 * i0, b, bl.x);
        block_dip(k, m, down2 + 3 * i0, r2 + i0, ww, &bl);
        block_columns(k, &bl, &cols, m, np, a2, dw, 1, jac + n1 + i0, rows);
    }
    return 0;
}
