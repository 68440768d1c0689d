/*
 * Tilt-compensated heading without trigonometric tilt angles.
 *
 * With d the down direction and m the field (body axes), E = d x m points
 * east and N = E x d north, both scaled by |E| and |E||d|. The heading of
 * body +x is atan2(E.x / |E|, N.x / (|E||d|)) = atan2(|d| E_x, N_x):
 * one square root and one atan2, whatever the units of d and m.
 */
#include <math.h>

#include "ecompass.h"
#include "internal.h"

/* Body +x closer to vertical than this (relative horizontal length, about
 * 0.006 deg) has no heading worth reporting in float32. */
#define ECOMPASS_MIN_HORIZONTAL 1e-4f

#ifdef ECOMPASS_FAST_ATAN2
/*
 * atan2 in radians without libm: the octant is folded onto [0, 1], where
 * atan(a) = a (c1 + c3 a^2 + c5 a^4 + c7 a^6 + c9 a^8) (Abramowitz and
 * Stegun 4.4.49, |error| <= 1e-5 rad). Over a sweep of 10^6 headings the
 * heading differs from float64 atan2 by at most 7e-4 deg (c/tests, the
 * "fast atan2" line); one division and no branches beyond the folding.
 * The caller guarantees y and x are finite and not both zero.
 */
static float ecompass_atan2f(float y, float x)
{
    const float ax = fabsf(x), ay = fabsf(y);
    const int steep = ay > ax;
    const float a = steep ? ax / ay : ay / ax;
    const float s = a * a;
    float r = a * (0.9998660f + s * (-0.3302995f + s * (0.1801410f + s * (-0.0851330f + s * 0.0208351f))));
    if (steep) {
        r = 1.57079633f - r;
    }
    if (x < 0.0f) {
        r = 3.14159265f - r;
    }
    return y < 0.0f ? -r : r;
}
#else
#define ecompass_atan2f atan2f
#endif

float ecompass_heading_deg(const float accel[3], const float mag[3], ecompass_accel_convention conv)
{
    float d[3];
    ecompass_down(accel, conv == ECOMPASS_SPECIFIC_FORCE, d);
    const float ex = d[1] * mag[2] - d[2] * mag[1];
    const float ey = d[2] * mag[0] - d[0] * mag[2];
    const float ez = d[0] * mag[1] - d[1] * mag[0];
    const float nx = ey * d[2] - ez * d[1];
    const float dd = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
    const float ee = ex * ex + ey * ey + ez * ez;
    const float dn = sqrtf(dd);
    const float hx = dn * ex;
    /* Also false for zero vectors, parallel vectors and NaN. */
    if (!(hx * hx + nx * nx > ECOMPASS_MIN_HORIZONTAL * ECOMPASS_MIN_HORIZONTAL * ee * dd)) {
        return NAN;
    }
    float h = ecompass_atan2f(hx, nx) * ECOMPASS_DEG_PER_RAD;
    if (h < 0.0f) {
        h += 360.0f;
    }
    if (h >= 360.0f) { /* -tiny + 360 rounds to 360 */
        h = 0.0f;
    }
    return h;
}

float ecompass_true_heading_deg(float magnetic_heading_deg, float declination_deg)
{
    float h = fmodf(magnetic_heading_deg + declination_deg, 360.0f);
    if (h < 0.0f) {
        h += 360.0f;
    }
    if (h >= 360.0f) {
        h = 0.0f;
    }
    return h;
}
