/*
 * Residuals and Jacobian of the geometric calibration fit (see
 * include/ecompass_fit_rows.h; called from ecompass.fit.rows_kernel).
 *
 * numpy builds them from some forty whole-array passes with temporaries;
 * on the few thousand thinned samples of a fit that overhead, not the
 * arithmetic, was most of the fit's time. Here each sample is one pass.
 */
#include <math.h>

#include "ecompass_fit_rows.h"

/* Clip of the dip sine inside asin: ecompass.fit.geometric._XMAX. */
#define XMAX (1.0 - 1e-9)

/* np.clip: NaN stays NaN (the comparisons are false). */
static double clip(double v)
{
    return v > XMAX ? XMAX : (v < -XMAX ? -XMAX : v);
}

/* c = M (m - b) for one sample; returns |c|. */
static double field(const double *mag, const double *b, const double *m, double *x, double *c)
{
    x[0] = mag[0] - b[0];
    x[1] = mag[1] - b[1];
    x[2] = mag[2] - b[2];
    for (int a = 0; a < 3; a++) {
        c[a] = x[0] * m[3 * a] + x[1] * m[3 * a + 1] + x[2] * m[3 * a + 2];
    }
    return sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2]);
}

void ecompass_fit_residuals(size_t n1, const double *mag1, size_t n2, const double *mag2, const double *down2,
                            const double *coef, double *r1, double *t2)
{
    const double *b = coef, *m = coef + 3;
    const double g = coef[13], s1 = coef[14];
    double x[3], c[3];
    for (size_t i = 0; i < n1; i++) {
        const double n = field(mag1 + 3 * i, b, m, x, c);
        r1[i] = ((n - 1.0) / g) / s1;
    }
    for (size_t i = 0; i < n2; i++) {
        const double *d = down2 + 3 * i;
        const double n = field(mag2 + 3 * i, b, m, x, c);
        t2[i] = clip((d[0] * c[0] + d[1] * c[1] + d[2] * c[2]) / n);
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

/* row[j] = d(gv . M x)/dp_j - (gv^T M) db/dp_j: numpy's dm @ jm - (gv @ m) @ jb, summing only
 * the non-zero terms (each column of the linear models has one or two; a full dense sum
 * would be a chain of 12 dependent additions per parameter). */
static void chain(size_t np, const columns *cols, const double *m, const double *gv, const double *x,
                  double *row)
{
    double e[12];
    for (int a = 0; a < 3; a++) {
        for (int k = 0; k < 3; k++) {
            e[3 * a + k] = gv[a] * x[k];
        }
        e[9 + a] = -(gv[0] * m[a] + gv[1] * m[3 + a] + gv[2] * m[6 + a]);
    }
    for (size_t j = 0; j < np; j++) {
        double s = 0.0;
        for (size_t t = cols->start[j]; t < cols->start[j + 1]; t++) {
            s += e[cols->k[t]] * cols->v[t];
        }
        row[j] = s;
    }
}

/* The models whose M is linear in the parameters (ecompass.fit.geometric._linear_derivatives):
 * their dM/dp and db/dp are fixed patterns of ones, so their columns are a product or a sum of
 * two. Which one (if any) the given derivatives are is checked entry by entry. */
enum { GENERIC, NONE, OFFSET, DIAGONAL, FULL };

static int linear_layout(size_t np, const double *jmb)
{
    static const int iu[6][2] = {{0, 0}, {0, 1}, {0, 2}, {1, 1}, {1, 2}, {2, 2}};
    int layout;
    switch (np) {
    case 2: layout = NONE; break;
    case 5: layout = OFFSET; break;
    case 7: layout = DIAGONAL; break;
    case 10: layout = FULL; break;
    default: return GENERIC;
    }
    double want[12 * 10] = {0};
    if (layout != NONE) {
        for (size_t b = 0; b < 3; b++) {
            want[(9 + b) * np + b] = 1.0;
        }
    }
    if (layout == NONE || layout == OFFSET) {
        const size_t col = layout == NONE ? 0 : 3;
        want[0 * np + col] = want[4 * np + col] = want[8 * np + col] = 1.0;
    } else if (layout == DIAGONAL) {
        want[0 * np + 3] = want[4 * np + 4] = want[8 * np + 5] = 1.0;
    } else {
        for (size_t col = 0; col < 6; col++) {
            const size_t i = (size_t)iu[col][0], j = (size_t)iu[col][1];
            want[(3 * i + j) * np + 3 + col] = 1.0;
            want[(3 * j + i) * np + 3 + col] = 1.0;
        }
    }
    for (size_t k = 0; k < 12 * np; k++) {
        if (jmb[k] != want[k]) {
            return GENERIC;
        }
    }
    return layout;
}

/* chain() for a linear layout, written out: numpy's _chain_linear. */
static void chain_linear(int layout, const double *m, const double *gv, const double *x, double *row)
{
    if (layout == NONE) {
        row[0] = gv[0] * x[0] + gv[1] * x[1] + gv[2] * x[2];
        row[1] = 0.0;
        return;
    }
    for (int b = 0; b < 3; b++) {
        row[b] = -(gv[0] * m[b] + gv[1] * m[3 + b] + gv[2] * m[6 + b]);
    }
    if (layout == OFFSET) {
        row[3] = gv[0] * x[0] + gv[1] * x[1] + gv[2] * x[2];
        row[4] = 0.0;
    } else if (layout == DIAGONAL) {
        row[3] = gv[0] * x[0];
        row[4] = gv[1] * x[1];
        row[5] = gv[2] * x[2];
        row[6] = 0.0;
    } else {
        row[3] = gv[0] * x[0];
        row[4] = gv[0] * x[1] + gv[1] * x[0];
        row[5] = gv[0] * x[2] + gv[2] * x[0];
        row[6] = gv[1] * x[1];
        row[7] = gv[1] * x[2] + gv[2] * x[1];
        row[8] = gv[2] * x[2];
        row[9] = 0.0;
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
    const int layout = linear_layout(np, deriv);
    if (layout == GENERIC) {
        nonzero_columns(np, deriv, &cols);
    }
    const double a1 = 1.0 / (g * s1), gg1 = g * g * s1, a2 = 1.0 / w, ww = w * w;
    double x[3], c[3];
    for (size_t i = 0; i < n1; i++) {
        const double n = field(mag1 + 3 * i, b, m, x, c);
        const double nn = n > 0 ? n : 1.0;
        const double u[3] = {c[0] / nn, c[1] / nn, c[2] / nn};
        double *row = jac + i * np;
        if (layout == GENERIC) {
            chain(np, &cols, m, u, x, row);
        } else {
            chain_linear(layout, m, u, x, row);
        }
        const double q = (nn - 1.0) / gg1;
        for (size_t j = 0; j < np; j++) {
            /* Only M's parameters change the gain (dg is 0 elsewhere, and q may be huge). */
            row[j] = dg[j] != 0.0 ? row[j] * a1 - q * dg[j] : row[j] * a1;
        }
    }
    for (size_t i = 0; i < n2; i++) {
        const double *d = down2 + 3 * i;
        const double n = field(mag2 + 3 * i, b, m, x, c);
        const double nn = n > 0 ? n : 1.0;
        const double u[3] = {c[0] / nn, c[1] / nn, c[2] / nn};
        const double dd = clip(d[0] * u[0] + d[1] * u[1] + d[2] * u[2]);
        const double den = nn * sqrt(1.0 - dd * dd);
        const double gv[3] = {(d[0] - dd * u[0]) / den, (d[1] - dd * u[1]) / den, (d[2] - dd * u[2]) / den};
        double *row = jac + (n1 + i) * np;
        if (layout == GENERIC) {
            chain(np, &cols, m, gv, x, row);
        } else {
            chain_linear(layout, m, gv, x, row);
        }
        row[np - 1] -= 1.0; /* d(-delta)/d delta */
        const double q = r2[i] / ww;
        for (size_t j = 0; j < np; j++) {
            row[j] = dw[j] != 0.0 ? row[j] * a2 - q * dw[j] : row[j] * a2;
        }
    }
    return 0;
}
