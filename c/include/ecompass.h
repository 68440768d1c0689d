/*
 * ecompass C library: apply a magnetometer calibration and compute a
 * tilt-compensated heading, roll and pitch on a microcontroller.
 *
 * C99, float32, no heap, no state. Needs only sqrtf, atan2f and fmodf from
 * libm. The numbers agree with the Python package ecompass (ecompass.apply,
 * ecompass.heading) to 0.01 deg on the shared test vectors.
 *
 * Conventions (the same as ecompass):
 *   - Calibration: m = M (raw - offset), M row-major, in the units of raw.
 *   - Body axes are any right-handed frame; heading is that of body +x,
 *     degrees clockwise from magnetic north seen from above, in [0, 360).
 *   - ECOMPASS_GRAVITY: a level sensor reads +1 g on its downward axis;
 *     ECOMPASS_SPECIFIC_FORCE: +1 g on its upward axis (real accelerometers).
 *   - Pitch is the elevation of body +x above the horizon (nose up positive);
 *     roll is the right-hand rotation about body +x (right side down positive
 *     in a z-down frame). Both in (-180, 180].
 *   - Undefined results are NaN: zero or non-finite inputs, a field parallel to
 *     gravity, or (heading only) body +x within about 0.006 deg of vertical.
 */
#ifndef ECOMPASS_H
#define ECOMPASS_H

#ifdef __cplusplus
extern "C" {
#endif

/* m = M (raw - offset): offset in the units of raw, matrix dimensionless, row-major. */
typedef struct {
    float offset[3];
    float matrix[9];
} ecompass_calibration;

/* Sign of the accelerometer at rest. */
typedef enum {
    ECOMPASS_GRAVITY = 0,         /* +1 g on the axis pointing down */
    ECOMPASS_SPECIFIC_FORCE = 1   /* +1 g on the axis pointing up (what sensors output) */
} ecompass_accel_convention;

/* Which way body z points when level; only roll depends on it. */
typedef enum {
    ECOMPASS_Z_DOWN = 0,          /* x forward, y right, z down (FRD, NED) */
    ECOMPASS_Z_UP = 1             /* x forward, y left, z up (FLU, ENU, ROS) */
} ecompass_frame;

/* out = M (raw - offset). out may be the same array as raw. */
void ecompass_apply(const ecompass_calibration *cal, const float raw[3], float out[3]);

/* Heading of body +x in [0, 360) degrees from accelerometer and calibrated field
 * (both in body axes, any units). NaN when undefined. */
float ecompass_heading_deg(const float accel[3], const float mag[3], ecompass_accel_convention conv);

/* Roll and pitch, degrees, in (-180, 180] and [-90, 90]; NaN for a zero or non-finite accel. */
void ecompass_roll_pitch_deg(const float accel[3], ecompass_accel_convention conv, ecompass_frame frame,
                             float *roll_deg, float *pitch_deg);
float ecompass_roll_deg(const float accel[3], ecompass_accel_convention conv, ecompass_frame frame);
float ecompass_pitch_deg(const float accel[3], ecompass_accel_convention conv);

/* One heading update: ecompass_apply then ecompass_heading_deg. */
float ecompass_update(const ecompass_calibration *cal, const float accel[3], const float raw_mag[3],
                      ecompass_accel_convention conv);

/* True heading = magnetic heading + declination (east positive), wrapped to [0, 360). */
float ecompass_true_heading_deg(float magnetic_heading_deg, float declination_deg);

/* Map sensor axes to body axes: out[i] = sign(axes[i]) * in[|axes[i]| - 1], so {2, 1, -3}
 * means body x = sensor y, body y = sensor x, body z = -sensor z ("y,x,-z" in ecompass).
 * An invalid code gives NaN. out may be the same array as in. */
void ecompass_remap(const signed char axes[3], const float in[3], float out[3]);

#ifdef __cplusplus
}
#endif

#endif /* ECOMPASS_H */
