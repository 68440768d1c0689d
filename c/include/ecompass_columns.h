/*
 * ecompass column kernels: float64 loops over whole arrays for hosts (the
 * Python package loads them through ctypes). Not part of the firmware
 * library (ecompass.h, float32): they exist so that the package's heading
 * runs in one fused pass per block instead of a dozen numpy passes.
 *
 * Each kernel repeats the numpy formula's operations in the same order, so
 * a build without floating-point contraction (-ffp-contract=off) gives the
 * numpy path's bits. The transcendental functions stay with the caller
 * (numpy's vectorised atan2 and asin): a kernel writes their arguments, and
 * a finishing kernel turns the radians into the reported degrees.
 *
 * Arrays of 3-vectors are rows of 3 contiguous doubles, `stride` doubles
 * apart (3 for an (N, 3) C-ordered array, 0 for one vector broadcast).
 */
#ifndef ECOMPASS_COLUMNS_H
#define ECOMPASS_COLUMNS_H

#include <stddef.h>

#ifdef __cplusplus
extern "C" {
#endif

/* Heading arguments: heading = atan2(y, x) * 180/pi + 180 degrees, with
 *   s = dy^2 + dz^2,  r = |d|,
 *   y = (dz my - dy mz) r,  x = (dy my + dz mz) dx - mx s.
 * Both are NaN where there is no heading: s <= h2 |d|^2 (body +x within
 * sqrt(h2) of vertical; also zero or non-finite gravity), or y^2 + x^2 zero
 * (field parallel to gravity, zero field) or not finite. */
void ecompass_heading_args(size_t n, const double *down, ptrdiff_t down_stride,
                           const double *mag, ptrdiff_t mag_stride, double h2,
                           double *y, double *x);

/* As ecompass_heading_args, plus the pitch argument pa = clip(-dx / r, -1, 1)
 * (pitch = asin(pa)) and the roll arguments ry = z_sign dy, rx = z_sign dz
 * (roll = atan2(ry, rx)), NaN where r is zero or not finite. */
void ecompass_attitude_args(size_t n, const double *down, ptrdiff_t down_stride,
                            const double *mag, ptrdiff_t mag_stride, double h2, double z_sign,
                            double *y, double *x, double *pa, double *ry, double *rx);

/* In place: h = h deg + 180, then 0 where that rounds to 360 (atan2 gave +pi). */
void ecompass_heading_finish(size_t n, double deg, double *h);

/* In place: ecompass_heading_finish on h, and roll, pitch *= deg. */
void ecompass_attitude_finish(size_t n, double deg, double *h, double *roll, double *pitch);

/* Body-to-earth quaternions (w, x, y, z; w >= 0) from gravity and field, 4 doubles per row
 * into q: the rotation whose rows are north, east, down in body axes (enu != 0: east,
 * north, up). NaN rows where gravity or the field is zero or not finite, or parallel. */
void ecompass_triad_quaternion(size_t n, const double *down, ptrdiff_t down_stride,
                               const double *mag, ptrdiff_t mag_stride, int enu, double *q);

/* out = m - b for each row (rows of m `stride` doubles apart; out contiguous, 3 per row):
 * the bits of numpy's m - b, without its slow broadcast over rows of 3. */
void ecompass_subtract_rows(size_t n, const double *m, ptrdiff_t stride, const double *b, double *out);

/* |v| of each row, sqrt((x^2 + y^2) + z^2): the bits of np.linalg.norm(v, axis=1). */
void ecompass_row_norms(size_t n, const double *v, ptrdiff_t stride, double *out);

/* Largest |component| of each row, NaN skipped, 0 for a row of NaN: the
 * value of np.nanmax(np.abs(v), axis=1, initial=0.0). */
void ecompass_row_max_abs(size_t n, const double *v, ptrdiff_t stride, double *out);

/* Unit quaternions (w, x, y, z; w >= 0) of n contiguous rows of 4: the bits of
 * ecompass.quaternion.normalise. */
void ecompass_quat_normalise(size_t n, const double *q, double *out);

/* The same of quaternions given as four columns of n values (w, x, y, z), into rows of 4. */
void ecompass_quat_normalise_columns(size_t n, const double *w, const double *x, const double *y,
                                     const double *z, double *out);

/* ecompass.quaternion.interpolate's np.interp of rows of 4 (f, at m strictly increasing finite times xp)
 * at n finite times x, then normalised: numpy's interpolation steps, one search for the four (slopes:
 * a buffer of m - 1 rows of 4). */
void ecompass_quat_interp(size_t n, const double *x, size_t m, const double *xp, const double *f, double *slopes,
                          double *out);

/* ecompass.quaternion.to_earth(q, "ned") of n contiguous rows of 4 (a: ENU_TO_NED). */
void ecompass_quat_enu_to_ned(size_t n, const double *q, const double *a, double *out);

/* Rotation matrices (9 doubles per row, row-major) of n unit quaternions, column j being
 * ecompass.quaternion.rotate(q, eye[j]) with eye the 3x3 identity (passed in). */
void ecompass_quat_matrices(size_t n, const double *q, const double *eye, double *r);

/* The azimuth residual's row steps (ecompass.calibration_gyro_check.azimuth_residual_deg): the
 * field's earth-frame horizontal direction under q, and the angle arguments against its moving mean. */
void ecompass_azimuth_directions(size_t n, const double *q, const double *m, const unsigned char *valid,
                                 double *cx, double *cy, unsigned char *ok);
void ecompass_azimuth_arguments(size_t n, const double *cx, const double *cy, const double *mx, const double *my,
                                const unsigned char *ok, double *y, double *x);

/* ecompass.fusion._attitude's row steps: to_earth, down in body axes, and the atan2/asin arguments of
 * roll, pitch and heading (hok: the heading's horizontal test); then, after numpy's atan2/asin, the
 * degrees, the heading's NaN and its wrap into [0, 360). */
void ecompass_fused_attitude_args(size_t n, const double *q_enu, const double *a, int ned, double z_sign,
                                  double min_h, double *q, double *d, double *hy, double *hx,
                                  unsigned char *hok, double *pa, double *ry, double *rx);
void ecompass_fused_attitude_finish(size_t n, double deg, const unsigned char *hok, double *h, double *roll,
                                    double *pitch, double *dip);

/* The gyro stage's running sums (ecompass.calibration_gyro_check, ecompass.gyro_conventions), numpy's
 * order: block means of a scaled input with non-finite rows zeroed; the cumulative trapezoid of a rate;
 * the means of a rate over every window of `width` rows, component by component. */
void ecompass_block_means(size_t m, size_t k, const double *x, double scale, double *out);
void ecompass_trapezoid_cumsum(size_t n, const double *t, const double *g, double *cum);
void ecompass_window_means(size_t n, const double *g, size_t width, double *ring, double *out);

/* estimate_offset's squared differences of the gyro's window means against the static rate, nl lags at
 * once (index clipped into the nm means; lags, first: int64). */
/* The relative rotations a^T b of m pairs of rotation matrices (np.einsum's order) and the arguments of
 * their rotation vectors (ecompass.gyro_conventions._rotvec): the arccos argument c and the half
 * differences v (3 per row). */
void ecompass_relative_rotation_args(size_t m, const double *a, const double *b, double *c, double *v);

void ecompass_lag_squares(size_t nl, const long long *lags, size_t nc, const long long *first, size_t nm,
                          const double *mean, const double *w, double *s);

#ifdef __cplusplus
}
#endif

#endif /* ECOMPASS_COLUMNS_H */
