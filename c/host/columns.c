/*
 * Float64 column kernels for hosts (see include/ecompass_columns.h).
 *
 * The operations and their order are those of ecompass.heading's numpy
 * blocks: build with -ffp-contract=off (no fused multiply-add) to keep them.
 * The loops are branch-free so that the compiler vectorises them; on x86-64
 * with GCC or Clang each is also built for AVX2 and AVX-512 and the best one
 * for the running CPU is chosen at load time (same bits: IEEE operations).
 */
#include <float.h>
#include <math.h>

#include "ecompass_clones.h"
#include "ecompass_columns.h"

/* NAN is a float; the loops need a double. */
#define NAN_D ((double)NAN)

#define ECOMPASS_HEADING_ROW(dx, dy, dz, mx, my, mz)                         \
    const double s = dy * dy + dz * dz;                                      \
    const double d2 = dx * dx + s;                                           \
    const double r = sqrt(d2);                                               \
    const double ey = (dz * my - dy * mz) * r;                               \
    const double p = (dy * my + dz * mz) * dx - mx * s;                      \
    const double q = ey * ey + p * p;                                        \
    /* Written so that NaN anywhere fails the test. */                       \
    const int ok = (s > d2 * h2) & (q > 0.0) & (q < HUGE_VAL)

ECOMPASS_CLONES
static void heading_rows(size_t n, const double *restrict d, const double *restrict m, double h2,
                         double *restrict y, double *restrict x)
{
    for (size_t i = 0; i < n; i++) {
        const double dx = d[3 * i], dy = d[3 * i + 1], dz = d[3 * i + 2];
        const double mx = m[3 * i], my = m[3 * i + 1], mz = m[3 * i + 2];
        ECOMPASS_HEADING_ROW(dx, dy, dz, mx, my, mz);
        y[i] = ok ? ey : NAN_D;
        x[i] = ok ? p : NAN_D;
    }
}

ECOMPASS_CLONES
static void attitude_rows(size_t n, const double *restrict d, const double *restrict m, double h2,
                          double z_sign, double *restrict y, double *restrict x, double *restrict pa,
                          double *restrict ry, double *restrict rx)
{
    for (size_t i = 0; i < n; i++) {
        const double dx = d[3 * i], dy = d[3 * i + 1], dz = d[3 * i + 2];
        const double mx = m[3 * i], my = m[3 * i + 1], mz = m[3 * i + 2];
        ECOMPASS_HEADING_ROW(dx, dy, dz, mx, my, mz);
        y[i] = ok ? ey : NAN_D;
        x[i] = ok ? p : NAN_D;
        const double t = -(dx / r);
        /* Clipped like np.clip: NaN stays NaN. */
        pa[i] = t < -1.0 ? -1.0 : (t > 1.0 ? 1.0 : t);
        const int has_roll = (r > 0.0) & (r < HUGE_VAL);
        ry[i] = has_roll ? z_sign * dy : NAN_D;
        rx[i] = has_roll ? z_sign * dz : NAN_D;
    }
}

/* Rows `stride` doubles apart (a broadcast vector, a strided view): copied
 * into blocks of contiguous rows for the loops above. */
#define ECOMPASS_BLOCK 256

static void gather(size_t k, const double *v, ptrdiff_t stride, double *out)
{
    for (size_t i = 0; i < k; i++) {
        out[3 * i] = v[0];
        out[3 * i + 1] = v[1];
        out[3 * i + 2] = v[2];
        v += stride;
    }
}

/* |v| of each row: sqrt((x^2 + y^2) + z^2), the order of np.linalg.norm(v, axis=1). */
ECOMPASS_CLONES
static void norm_rows(size_t n, const double *restrict v, double *restrict out)
{
    for (size_t i = 0; i < n; i++) {
        const double x = v[3 * i], y = v[3 * i + 1], z = v[3 * i + 2];
        out[i] = sqrt((x * x + y * y) + z * z);
    }
}

void ecompass_row_norms(size_t n, const double *v, ptrdiff_t stride, double *out)
{
    if (stride == 3) {
        norm_rows(n, v, out);
        return;
    }
    double b[3 * ECOMPASS_BLOCK];
    for (size_t i = 0; i < n; i += ECOMPASS_BLOCK) {
        const size_t k = n - i < ECOMPASS_BLOCK ? n - i : ECOMPASS_BLOCK;
        gather(k, v + (ptrdiff_t)i * stride, stride, b);
        norm_rows(k, b, out + i);
    }
}

/* Largest |component| of each row, NaN skipped, 0 for a row of NaN:
 * np.nanmax(np.abs(v), axis=1, initial=0.0) (a maximum: no rounding). */
void ecompass_row_max_abs(size_t n, const double *v, ptrdiff_t stride, double *out)
{
    for (size_t i = 0; i < n; i++, v += stride) {
        double m = 0.0;
        for (int k = 0; k < 3; k++) {
            const double a = fabs(v[k]);
            m = a > m ? a : m;      /* false for NaN: skipped */
        }
        out[i] = m;
    }
}

/* out = m - b for each row: one IEEE subtraction per value, so the bits of numpy's (m - b). */
ECOMPASS_CLONES
static void subtract_rows(size_t n, const double *restrict m, double b0, double b1, double b2,
                          double *restrict out)
{
    for (size_t i = 0; i < n; i++) {
        out[3 * i] = m[3 * i] - b0;
        out[3 * i + 1] = m[3 * i + 1] - b1;
        out[3 * i + 2] = m[3 * i + 2] - b2;
    }
}

void ecompass_subtract_rows(size_t n, const double *m, ptrdiff_t stride, const double *b, double *out)
{
    if (stride == 3) {
        subtract_rows(n, m, b[0], b[1], b[2], out);
        return;
    }
    for (size_t i = 0; i < n; i++, m += stride) {
        out[3 * i] = m[0] - b[0];
        out[3 * i + 1] = m[1] - b[1];
        out[3 * i + 2] = m[2] - b[2];
    }
}

void ecompass_heading_args(size_t n, const double *down, ptrdiff_t down_stride,
                           const double *mag, ptrdiff_t mag_stride, double h2,
                           double *y, double *x)
{
    if (down_stride == 3 && mag_stride == 3) {
        heading_rows(n, down, mag, h2, y, x);
        return;
    }
    double db[3 * ECOMPASS_BLOCK], mb[3 * ECOMPASS_BLOCK];
    for (size_t i = 0; i < n; i += ECOMPASS_BLOCK) {
        const size_t k = n - i < ECOMPASS_BLOCK ? n - i : ECOMPASS_BLOCK;
        gather(k, down + (ptrdiff_t)i * down_stride, down_stride, db);
        gather(k, mag + (ptrdiff_t)i * mag_stride, mag_stride, mb);
        heading_rows(k, db, mb, h2, y + i, x + i);
    }
}

void ecompass_attitude_args(size_t n, const double *down, ptrdiff_t down_stride,
                            const double *mag, ptrdiff_t mag_stride, double h2, double z_sign,
                            double *y, double *x, double *pa, double *ry, double *rx)
{
    if (down_stride == 3 && mag_stride == 3) {
        attitude_rows(n, down, mag, h2, z_sign, y, x, pa, ry, rx);
        return;
    }
    double db[3 * ECOMPASS_BLOCK], mb[3 * ECOMPASS_BLOCK];
    for (size_t i = 0; i < n; i += ECOMPASS_BLOCK) {
        const size_t k = n - i < ECOMPASS_BLOCK ? n - i : ECOMPASS_BLOCK;
        gather(k, down + (ptrdiff_t)i * down_stride, down_stride, db);
        gather(k, mag + (ptrdiff_t)i * mag_stride, mag_stride, mb);
        attitude_rows(k, db, mb, h2, z_sign, y + i, x + i, pa + i, ry + i, rx + i);
    }
}

ECOMPASS_CLONES
void ecompass_heading_finish(size_t n, double deg, double *h)
{
    for (size_t i = 0; i < n; i++) {
        const double v = h[i] * deg + 180.0;
        h[i] = v >= 360.0 ? 0.0 : v;
    }
}

ECOMPASS_CLONES
void ecompass_attitude_finish(size_t n, double deg, double *h, double *roll, double *pitch)
{
    for (size_t i = 0; i < n; i++) {
        const double v = h[i] * deg + 180.0;
        h[i] = v >= 360.0 ? 0.0 : v;
        roll[i] *= deg;
        pitch[i] *= deg;
    }
}

/* np.nan_to_num(c, nan=-1.0): the Shepperd branch choice of ecompass.quaternion.from_matrix. */
static double nan_to_num_minus1(double c)
{
    if (c != c) return -1.0;
    if (c == HUGE_VAL) return DBL_MAX;
    if (c == -HUGE_VAL) return -DBL_MAX;
    return c;
}

/* ecompass.quaternion.from_triad row by row, its numpy operations in the same order:
 * level_frame's unit vectors and cross products, then from_matrix's Shepperd step
 * and normalise (w >= 0). */
void ecompass_triad_quaternion(size_t n, const double *down, ptrdiff_t down_stride,
                               const double *mag, ptrdiff_t mag_stride, int enu, double *q)
{
    for (size_t i = 0; i < n; i++, down += down_stride, mag += mag_stride, q += 4) {
        const double dn = sqrt((down[0] * down[0] + down[1] * down[1]) + down[2] * down[2]);
        const double d0 = down[0] / dn, d1 = down[1] / dn, d2 = down[2] / dn;
        const double c0 = d1 * mag[2] - d2 * mag[1];
        const double c1 = d2 * mag[0] - d0 * mag[2];
        const double c2 = d0 * mag[1] - d1 * mag[0];
        const double cn = sqrt((c0 * c0 + c1 * c1) + c2 * c2);
        const double e0 = c0 / cn, e1 = c1 / cn, e2 = c2 / cn;
        const double n0 = e1 * d2 - e2 * d1;
        const double n1 = e2 * d0 - e0 * d2;
        const double n2 = e0 * d1 - e1 * d0;
        double r[3][3];
        if (enu) {
            r[0][0] = e0; r[0][1] = e1; r[0][2] = e2;
            r[1][0] = n0; r[1][1] = n1; r[1][2] = n2;
            r[2][0] = -d0; r[2][1] = -d1; r[2][2] = -d2;
        } else {
            r[0][0] = n0; r[0][1] = n1; r[0][2] = n2;
            r[1][0] = e0; r[1][1] = e1; r[1][2] = e2;
            r[2][0] = d0; r[2][1] = d1; r[2][2] = d2;
        }
        int finite = 1;
        for (int a = 0; a < 3; a++)
            for (int b = 0; b < 3; b++)
                finite &= isfinite(r[a][b]) != 0;
        if (!finite) {
            q[0] = q[1] = q[2] = q[3] = (double)NAN;
            continue;
        }
        const double tr = (r[0][0] + r[1][1]) + r[2][2];
        const double cand[4] = {1.0 + tr, (1.0 + 2.0 * r[0][0]) - tr, (1.0 + 2.0 * r[1][1]) - tr,
                                (1.0 + 2.0 * r[2][2]) - tr};
        int k = 0;
        double best = nan_to_num_minus1(cand[0]);
        for (int j = 1; j < 4; j++) {
            const double c = nan_to_num_minus1(cand[j]);
            if (c > best) { best = c; k = j; }
        }
        const double s = sqrt(cand[k] > 1e-300 ? cand[k] : 1e-300) * 2.0;
        double w, x, y, z;
        if (k == 0) {
            w = s / 4.0; x = (r[2][1] - r[1][2]) / s; y = (r[0][2] - r[2][0]) / s; z = (r[1][0] - r[0][1]) / s;
        } else if (k == 1) {
            w = (r[2][1] - r[1][2]) / s; x = s / 4.0; y = (r[0][1] + r[1][0]) / s; z = (r[0][2] + r[2][0]) / s;
        } else if (k == 2) {
            w = (r[0][2] - r[2][0]) / s; x = (r[0][1] + r[1][0]) / s; y = s / 4.0; z = (r[1][2] + r[2][1]) / s;
        } else {
            w = (r[1][0] - r[0][1]) / s; x = (r[0][2] + r[2][0]) / s; y = (r[1][2] + r[2][1]) / s; z = s / 4.0;
        }
        const double qn = sqrt(((w * w + x * x) + y * y) + z * z);
        w /= qn; x /= qn; y /= qn; z /= qn;
        if (w < 0.0) { w = -w; x = -x; y = -y; z = -z; }
        q[0] = w; q[1] = x; q[2] = y; q[3] = z;
    }
}

/* ecompass.quaternion.normalise of one row (w, x, y, z) into o: q / |q| with
 * |q| = sqrt(((w^2 + x^2) + y^2) + z^2) (np.linalg.norm's order over a row of 4),
 * then the sign flipped where w < 0 (false for NaN, as np.where). */
static inline void normalise_row(double w, double x, double y, double z, double *restrict o)
{
    const double s = sqrt(((w * w + x * x) + y * y) + z * z);
    w = w / s; x = x / s; y = y / s; z = z / s;
    const int flip = w < 0.0;
    o[0] = flip ? -w : w; o[1] = flip ? -x : x; o[2] = flip ? -y : y; o[3] = flip ? -z : z;
}

ECOMPASS_CLONES
void ecompass_quat_normalise(size_t n, const double *q, double *out)
{
    for (size_t i = 0; i < n; i++)
        normalise_row(q[4 * i], q[4 * i + 1], q[4 * i + 2], q[4 * i + 3], out + 4 * i);
}

/* ecompass.quaternion.to_earth(q, "ned"): multiply(a, q) with a = ENU_TO_NED (passed in,
 * so no product of a constant zero is folded away), each component's terms in the
 * order of ecompass.quaternion.multiply, then normalise_row. */
ECOMPASS_CLONES
void ecompass_quat_enu_to_ned(size_t n, const double *q, const double *a, double *out)
{
    const double w1 = a[0], x1 = a[1], y1 = a[2], z1 = a[3];
    for (size_t i = 0; i < n; i++) {
        const double w2 = q[4 * i], x2 = q[4 * i + 1], y2 = q[4 * i + 2], z2 = q[4 * i + 3];
        normalise_row(((w1 * w2 - x1 * x2) - y1 * y2) - z1 * z2,
                      ((w1 * x2 + x1 * w2) + y1 * z2) - z1 * y2,
                      ((w1 * y2 - x1 * z2) + y1 * w2) + z1 * x2,
                      ((w1 * z2 + x1 * y2) - y1 * x2) + z1 * w2, out + 4 * i);
    }
}

/* ecompass.quaternion.rotate(q, e_j) for the three unit vectors e_j, as the columns of
 * r (9 doubles per row, r[3 i + j] = component i of rotate(q, e_j)): t = 2 (u x v),
 * then (v + w t) + u x t, each cross product in np.cross's order. */
ECOMPASS_CLONES
void ecompass_quat_matrices(size_t n, const double *q, const double *eye, double *r)
{
    for (size_t i = 0; i < n; i++) {
        const double w = q[4 * i], u0 = q[4 * i + 1], u1 = q[4 * i + 2], u2 = q[4 * i + 3];
        for (size_t j = 0; j < 3; j++) {
            const double v0 = eye[3 * j], v1 = eye[3 * j + 1], v2 = eye[3 * j + 2];
            const double t0 = 2.0 * (u1 * v2 - u2 * v1);
            const double t1 = 2.0 * (u2 * v0 - u0 * v2);
            const double t2 = 2.0 * (u0 * v1 - u1 * v0);
            r[9 * i + j] = (v0 + w * t0) + (u1 * t2 - u2 * t1);
            r[9 * i + 3 + j] = (v1 + w * t1) + (u2 * t0 - u0 * t2);
            r[9 * i + 6 + j] = (v2 + w * t2) + (u0 * t1 - u1 * t0);
        }
    }
}

/* ecompass.calibration_gyro_check.azimuth_residual_deg's first row steps: the field (zero where
 * not valid) turned into the earth frame by q (the closed-form horizontal_rows, same order), its
 * horizontal direction (cx, cy) = (ex, ey) / hypot(ex, ey), and ok = valid, hypot > 0 and finite;
 * (0, 0) where not ok. m: contiguous rows of 3; q: of 4; valid, ok: one byte per row. */
ECOMPASS_CLONES
static void azimuth_earth(size_t k, const double *restrict q, const double *restrict m,
                          const unsigned char *restrict valid, double *restrict ex_, double *restrict ey_)
{
    for (size_t i = 0; i < k; i++) {
        const double w = q[4 * i], a = q[4 * i + 1], b = q[4 * i + 2], c = q[4 * i + 3];
        const double r00 = 1.0 - 2.0 * (b * b + c * c), r01 = 2.0 * (a * b - w * c), r02 = 2.0 * (a * c + w * b);
        const double r10 = 2.0 * (a * b + w * c), r11 = 1.0 - 2.0 * (a * a + c * c), r12 = 2.0 * (b * c - w * a);
        const int v = valid[i] != 0;
        const double m0 = v ? m[3 * i] : 0.0, m1 = v ? m[3 * i + 1] : 0.0, m2 = v ? m[3 * i + 2] : 0.0;
        ex_[i] = (r00 * m0 + r01 * m1) + r02 * m2;
        ey_[i] = (r10 * m0 + r11 * m1) + r12 * m2;
    }
}

ECOMPASS_CLONES
static void azimuth_unit(size_t k, const double *restrict ex_, const double *restrict ey_, const double *restrict h_,
                         const unsigned char *restrict valid, double *restrict cx, double *restrict cy,
                         unsigned char *restrict ok)
{
    for (size_t i = 0; i < k; i++) {
        const double h = h_[i];
        const int g = (valid[i] != 0) & (h > 0.0) & (h < HUGE_VAL);
        ok[i] = (unsigned char)g;
        cx[i] = g ? ex_[i] / h : 0.0;
        cy[i] = g ? ey_[i] / h : 0.0;
    }
}

/* Block by block in three loops: the earth-frame components (vectorised), hypot (a call), the unit
 * direction (vectorised). h >= 0 or NaN, so h < HUGE_VAL is isfinite(h) once h > 0 holds. */
void ecompass_azimuth_directions(size_t n, const double *q, const double *m, const unsigned char *valid,
                                 double *cx, double *cy, unsigned char *ok)
{
    double ex[ECOMPASS_BLOCK], ey[ECOMPASS_BLOCK], h[ECOMPASS_BLOCK];
    for (size_t i = 0; i < n; i += ECOMPASS_BLOCK) {
        const size_t k = n - i < ECOMPASS_BLOCK ? n - i : ECOMPASS_BLOCK;
        azimuth_earth(k, q + 4 * i, m + 3 * i, valid + i, ex, ey);
        for (size_t j = 0; j < k; j++)
            h[j] = hypot(ex[j], ey[j]);
        azimuth_unit(k, ex, ey, h, valid + i, cx + i, cy + i, ok + i);
    }
}

/* Its last row steps: the arguments of the angle of (cx, cy) against its moving mean (mx, my),
 * y = cy mx - cx my, x = cx mx + cy my (atan2(y, x) is the residual), NaN where not ok or
 * where the mean is (0, 0). */
ECOMPASS_CLONES
void ecompass_azimuth_arguments(size_t n, const double *cx, const double *cy, const double *mx, const double *my,
                                const unsigned char *ok, double *y, double *x)
{
    for (size_t i = 0; i < n; i++) {
        const double a = cx[i], b = cy[i], u = mx[i], v = my[i];
        const int k = (ok[i] != 0) & ((u != 0.0) | (v != 0.0));
        y[i] = k ? b * u - a * v : NAN_D;
        x[i] = k ? a * u + b * v : NAN_D;
    }
}

/* hypot(x, y) > h, with s = x^2 + y^2 from the caller: the sum's rounding (a few ulp) cannot move it
 * across h^2 outside the band (h^2 (1 -+ 1e-12)); inside it, or when s is not finite, hypot decides. */
static int hypot_above(double x, double y, double s, double h)
{
    const double h2 = h * h;
    if (s > h2 * (1.0 + 1e-12) && s < HUGE_VAL) return 1;
    if (s < h2 * (1.0 - 1e-12)) return 0;
    return hypot(x, y) > h;
}

/* ecompass.fusion._attitude's row steps before its atan2/asin (numpy's, so the same bits as numpy's own):
 * q = to_earth(q_enu) (ned: multiply by a = ENU_TO_NED, then normalise_row; enu: normalise_row),
 * down in body axes d (quaternion.down_in_body, in q's frame), the pitch argument pa = clip(-d0 / r)
 * and the roll arguments ry = z_sign d1 / r, rx = z_sign d2 / r with r = |d| (heading.roll_pitch_deg),
 * and the heading's atan2 arguments hy (east), hx (north) of body +x with hok = hypot(north, east) >
 * min_h (quaternion.heading_deg). q: 4 doubles per row; d: 3 per row. */
static inline void attitude_row(double w, double qa, double qb, double qc, double sign, int ned, double z_sign,
                                double *restrict d0_, double *restrict d1_, double *restrict d2_,
                                double *restrict hy, double *restrict hx, double *restrict hs, double *restrict pa,
                                double *restrict ry, double *restrict rx)
{
    /* sign = 1 (ned) or -1 (enu): down_in_body's z or -z. */
    const double d0 = sign * (2.0 * (qa * qc - w * qb)), d1 = sign * (2.0 * (qb * qc + w * qa));
    const double d2 = sign * (1.0 - 2.0 * (qa * qa + qb * qb));
    *d0_ = d0; *d1_ = d1; *d2_ = d2;
    const double r = sqrt((d0 * d0 + d1 * d1) + d2 * d2);
    /* Clipped like np.clip: NaN stays NaN. */
    const double t = -(d0 / r);
    *pa = t < -1.0 ? -1.0 : (t > 1.0 ? 1.0 : t);
    *ry = z_sign * (d1 / r);
    *rx = z_sign * (d2 / r);
    const double h0 = 1.0 - 2.0 * (qb * qb + qc * qc), h1 = 2.0 * (qa * qb + w * qc);
    const double north = ned ? h0 : h1, east = ned ? h1 : h0;
    *hy = east;
    *hx = north;
    *hs = north * north + east * east;
}

/* The block's rows; down in body axes goes to three columns (dc, ECOMPASS_BLOCK apart) and is
 * interleaved into d afterwards: stored as rows of 3 from the arithmetic, GCC 12 pairs its components
 * into vfmaddsub instructions, a fused multiply-add that -ffp-contract=off does not stop. */
ECOMPASS_CLONES
static void attitude_block(size_t k, const double *restrict q_enu, double w1, double x1, double y1, double z1,
                           int ned, double z_sign, double *restrict q, double *restrict dc, double *restrict d,
                           double *restrict hy, double *restrict hx, double *restrict hs, double *restrict pa,
                           double *restrict ry, double *restrict rx)
{
    double *restrict dc1 = dc + ECOMPASS_BLOCK, *restrict dc2 = dc + 2 * ECOMPASS_BLOCK;
    if (ned) {
        for (size_t i = 0; i < k; i++) {
            const double w2 = q_enu[4 * i], x2 = q_enu[4 * i + 1], y2 = q_enu[4 * i + 2], z2 = q_enu[4 * i + 3];
            double *o = q + 4 * i;
            normalise_row(((w1 * w2 - x1 * x2) - y1 * y2) - z1 * z2, ((w1 * x2 + x1 * w2) + y1 * z2) - z1 * y2,
                          ((w1 * y2 - x1 * z2) + y1 * w2) + z1 * x2, ((w1 * z2 + x1 * y2) - y1 * x2) + z1 * w2, o);
            attitude_row(o[0], o[1], o[2], o[3], 1.0, 1, z_sign, dc + i, dc1 + i, dc2 + i, hy + i, hx + i, hs + i,
                         pa + i, ry + i, rx + i);
        }
    } else {
        for (size_t i = 0; i < k; i++) {
            double *o = q + 4 * i;
            normalise_row(q_enu[4 * i], q_enu[4 * i + 1], q_enu[4 * i + 2], q_enu[4 * i + 3], o);
            attitude_row(o[0], o[1], o[2], o[3], -1.0, 0, z_sign, dc + i, dc1 + i, dc2 + i, hy + i, hx + i, hs + i,
                         pa + i, ry + i, rx + i);
        }
    }
    for (size_t i = 0; i < k; i++) {
        d[3 * i] = dc[i];
        d[3 * i + 1] = dc1[i];
        d[3 * i + 2] = dc2[i];
    }
}

void ecompass_fused_attitude_args(size_t n, const double *q_enu, const double *a, int ned, double z_sign,
                                  double min_h, double *q, double *d, double *hy, double *hx,
                                  unsigned char *hok, double *pa, double *ry, double *rx)
{
    /* Block by block: the row steps first (a loop the compiler vectorises), then hok in a scalar pass
     * over the block's squares hs (hypot is a call, made only in the band around min_h). */
    double hs[ECOMPASS_BLOCK], dc[3 * ECOMPASS_BLOCK];
    for (size_t i = 0; i < n; i += ECOMPASS_BLOCK) {
        const size_t k = n - i < ECOMPASS_BLOCK ? n - i : ECOMPASS_BLOCK;
        attitude_block(k, q_enu + 4 * i, a[0], a[1], a[2], a[3], ned, z_sign, q + 4 * i, dc, d + 3 * i, hy + i,
                       hx + i, hs, pa + i, ry + i, rx + i);
        for (size_t j = 0; j < k; j++)
            hok[i + j] = (unsigned char)hypot_above(hx[i + j], hy[i + j], hs[j], min_h);
    }
}

/* Its last steps, in place, after h = atan2(hy, hx), roll = atan2(ry, rx), pitch = asin(pa), dip = asin(...):
 * each times deg (np.degrees), the heading NaN where not hok and wrapped into [0, 360) as
 * quaternion.heading_deg does (+360 below 0, then -360 from 360). */
ECOMPASS_CLONES
void ecompass_fused_attitude_finish(size_t n, double deg, const unsigned char *hok, double *h, double *roll,
                                    double *pitch, double *dip)
{
    for (size_t i = 0; i < n; i++) {
        double v = hok[i] ? h[i] * deg : NAN_D;
        v = v < 0.0 ? v + 360.0 : v;
        h[i] = v >= 360.0 ? v - 360.0 : v;
        roll[i] *= deg;
        pitch[i] *= deg;
        dip[i] *= deg;
    }
}

/* np.nan_to_num of one value: NaN to 0, +-inf to +-DBL_MAX. */
static inline double nan_to_num(double v)
{
    if (v != v) return 0.0;
    if (v == HUGE_VAL) return DBL_MAX;
    if (v == -HUGE_VAL) return -DBL_MAX;
    return v;
}

/* ecompass.calibration_gyro_check.gyro_orientation's inputs: x (rows of 3) times scale, a row holding
 * a non-finite product set to zero, then the means of m blocks of k rows, each the rows added in
 * order and divided by k (_block_mean's bits). out: m rows of 3. */
ECOMPASS_CLONES
void ecompass_block_means(size_t m, size_t k, const double *x, double scale, double *out)
{
    for (size_t j = 0; j < m; j++) {
        double s0 = 0.0, s1 = 0.0, s2 = 0.0;
        for (size_t i = 0; i < k; i++) {
            const double *r = x + 3 * (j * k + i);
            double a = r[0] * scale, b = r[1] * scale, c = r[2] * scale;
            if (!(isfinite(a) && isfinite(b) && isfinite(c))) a = b = c = 0.0;
            if (i == 0) { s0 = a; s1 = b; s2 = c; }
            else { s0 += a; s1 += b; s2 += c; }
        }
        out[3 * j] = s0 / (double)k;
        out[3 * j + 1] = s1 / (double)k;
        out[3 * j + 2] = s2 / (double)k;
    }
}

/* ecompass.gyro_conventions.static_rotations' cumulative trapezoid of the rate: with g the rate
 * (rows of 3, each value through nan_to_num), cum[0] = 0 and cum[i + 1] = cum[i] + x[i] with
 * x[i] = (0.5 (g[i + 1] + g[i])) (t[i + 1] - t[i]) (cum[1] = x[0], as np.cumsum). cum: n rows of 3. */
void ecompass_trapezoid_cumsum(size_t n, const double *t, const double *g, double *cum)
{
    if (n == 0) return;
    cum[0] = cum[1] = cum[2] = 0.0;
    double s[3] = {0.0, 0.0, 0.0};
    for (size_t i = 0; i + 1 < n; i++) {
        const double dt = t[i + 1] - t[i];
        for (size_t c = 0; c < 3; c++) {
            const double x = (0.5 * (nan_to_num(g[3 * (i + 1) + c]) + nan_to_num(g[3 * i + c]))) * dt;
            s[c] = i == 0 ? x : s[c] + x;
            cum[3 * (i + 1) + c] = s[c];
        }
    }
}

/* ecompass.gyro_conventions.estimate_offset's window means of the rate: cum the running sum of g
 * (rows of 3, each value through nan_to_num; cum[0] = 0, cum[1] = g[0]), then for the n + 1 - width
 * windows j the mean (cum[j + width] - cum[j]) / width, written component by component: out[c (n + 1 -
 * width) + j]. Only the last width + 1 sums are held (ring: a buffer of width + 1 doubles). */
void ecompass_window_means(size_t n, const double *g, size_t width, double *ring, double *out)
{
    if (width == 0 || width > n) return;
    const size_t w = n + 1 - width, len = width + 1;
    for (size_t c = 0; c < 3; c++) {
        double s = 0.0;
        ring[0] = 0.0;
        /* at = i mod len, back = (i - width) mod len = (i + 1) mod len, kept by wrapping. */
        size_t at = 0;
        for (size_t i = 1; i <= n; i++) {
            const double v = nan_to_num(g[3 * (i - 1) + c]);
            s = i == 1 ? v : s + v;
            at = at + 1 == len ? 0 : at + 1;
            ring[at] = s;
            if (i >= width) {
                const size_t back = at + 1 == len ? 0 : at + 1;
                out[c * w + (i - width)] = (s - ring[back]) / (double)width;
            }
        }
    }
}

/* ecompass.gyro_conventions.estimate_offset's squared differences, for nl lags at once: with
 * j = first[i] + lags[l] clipped into [0, nm - 1], d_c = mean[c nm + j] - w[c nc + i] and
 * s[l nc + i] = (d_0 d_0 + d_1 d_1) + d_2 d_2 (numpy's take, -=, *= and d[0] + d[1] + d[2]). */
ECOMPASS_CLONES
void ecompass_lag_squares(size_t nl, const long long *lags, size_t nc, const long long *first, size_t nm,
                          const double *mean, const double *w, double *s)
{
    const long long top = (long long)nm - 1;
    for (size_t l = 0; l < nl; l++) {
        for (size_t i = 0; i < nc; i++) {
            long long j = first[i] + lags[l];
            j = j < 0 ? 0 : (j > top ? top : j);
            const double d0 = mean[j] - w[i];
            const double d1 = mean[(ptrdiff_t)nm + j] - w[nc + i];
            const double d2 = mean[2 * (ptrdiff_t)nm + j] - w[2 * nc + i];
            s[l * nc + i] = (d0 * d0 + d1 * d1) + d2 * d2;
        }
    }
}

/* ecompass.quaternion.normalise of quaternions given as four columns (w, x, y, z: n values each),
 * into rows of 4: np.stack(columns, axis=1) then normalise, without the stacked copy. */
ECOMPASS_CLONES
void ecompass_quat_normalise_columns(size_t n, const double *w, const double *x, const double *y,
                                     const double *z, double *out)
{
    for (size_t i = 0; i < n; i++)
        normalise_row(w[i], x[i], y[i], z[i], out + 4 * i);
}

/* ecompass.gyro_conventions' relative rotations and their rotation vectors' arguments: for each of the m
 * pairs of rotation matrices (9 doubles, row-major) a and b, rel = a^T b as
 * np.einsum("mji,mjk->mik", a, b) adds (((0 + p_0) + p_1) + p_2 over j), then _rotvec's
 * c = clip((trace(rel) - 1) / 2, -1, 1) (trace (rel00 + rel11) + rel22) and
 * v = (rel21 - rel12, rel02 - rel20, rel10 - rel01) / 2 (3 doubles per row). */
ECOMPASS_CLONES
void ecompass_relative_rotation_args(size_t m, const double *a, const double *b, double *c, double *v)
{
    for (size_t n = 0; n < m; n++) {
        const double *ra = a + 9 * n, *rb = b + 9 * n;
        double rel[9];
        for (int i = 0; i < 3; i++)
            for (int k = 0; k < 3; k++)
                rel[3 * i + k] = ((0.0 + ra[i] * rb[k]) + ra[3 + i] * rb[3 + k]) + ra[6 + i] * rb[6 + k];
        const double t = ((rel[0] + rel[4]) + rel[8] - 1.0) / 2.0;
        c[n] = t < -1.0 ? -1.0 : (t > 1.0 ? 1.0 : t);
        v[3 * n] = (rel[7] - rel[5]) / 2.0;
        v[3 * n + 1] = (rel[2] - rel[6]) / 2.0;
        v[3 * n + 2] = (rel[3] - rel[1]) / 2.0;
    }
}

/* np.interp(x, xp, f) for strictly increasing, finite xp (m values) and finite x (the caller checks
 * both), numpy's steps: f[0] below xp[0], f[m - 1] from xp[m - 1] on, f[j] at x == xp[j], otherwise
 * slope (x - xp[j]) + f[j] with slope = (f[j + 1] - f[j]) / (xp[j + 1] - xp[j]), tried from xp[j + 1]
 * when that is NaN, and f[j] when both are NaN and f[j] == f[j + 1]. */
static inline double interp_one(double xv, size_t j, const double *xp, double f0, double f1, double slope)
{
    if (xp[j] == xv) return f0;
    double r = slope * (xv - xp[j]) + f0;
    if (r != r) {
        r = slope * (xv - xp[j + 1]) + f1;
        if (r != r && f0 == f1) r = f0;
    }
    return r;
}

/* ecompass.quaternion.interpolate's np.interp of the four (sign-aligned) components, rows of 4 in f,
 * at the n times x, then normalise_row: the bits of np.stack([np.interp(...) ...]) and normalise. */
void ecompass_quat_interp(size_t n, const double *x, size_t m, const double *xp, const double *f, double *slopes,
                          double *out)
{
    /* The slopes once per interval, as numpy does when there are fewer knots than times (the same
     * quotient either way). slopes: m - 1 rows of 4. */
    for (size_t j = 0; j + 1 < m; j++)
        for (size_t c = 0; c < 4; c++)
            slopes[4 * j + c] = (f[4 * (j + 1) + c] - f[4 * j + c]) / (xp[j + 1] - xp[j]);
    size_t j = 0;
    for (size_t i = 0; i < n; i++) {
        const double xv = x[i];
        double v[4];
        if (m == 1 || xv <= xp[0]) {
            for (size_t c = 0; c < 4; c++) v[c] = f[c];
        } else if (xv >= xp[m - 1]) {
            for (size_t c = 0; c < 4; c++) v[c] = f[4 * (m - 1) + c];
        } else {
            /* xp[j] <= xv < xp[j + 1]: from the last row's j when the times go on, else by bisection. */
            if (!(xp[j] <= xv)) {
                size_t lo = 0, hi = m - 1;
                while (hi - lo > 1) {
                    const size_t mid = lo + (hi - lo) / 2;
                    if (xp[mid] <= xv) lo = mid; else hi = mid;
                }
                j = lo;
            }
            while (xp[j + 1] <= xv) j++;
            for (size_t c = 0; c < 4; c++)
                v[c] = interp_one(xv, j, xp, f[4 * j + c], f[4 * (j + 1) + c], slopes[4 * j + c]);
        }
        normalise_row(v[0], v[1], v[2], v[3], out + 4 * i);
    }
}
