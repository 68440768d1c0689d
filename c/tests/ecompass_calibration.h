/*
 * ecompass calibration exported for the ecompass C library
 * equation: m = M (raw - offset), M row-major (ecompass_apply)
 * magnetometer units: gauss; axes: body (file columns mapped with mag_axes y,x,-z)
 * source: model full, 0 samples, residual 0 %, field strength 0.5 G, created 2026-01-01T00:00:00Z by ecompass test vectors
 *
 * Use (raw_mag in gauss, raw_acc in any units, both as the sensor reports them):
 *   ecompass_remap(ECOMPASS_MAG_AXES, raw_mag, mag);      raw registers -> body axes
 *   ecompass_apply(&ECOMPASS_CALIBRATION, mag, m);        m = M (mag - offset)
 *   ecompass_remap(ECOMPASS_ACCEL_AXES, raw_acc, acc);
 *   heading = ecompass_heading_deg(acc, m, ECOMPASS_CAL_ACCEL_CONVENTION);
 *   ecompass_roll_pitch_deg(acc, ECOMPASS_CAL_ACCEL_CONVENTION, ECOMPASS_CAL_FRAME, &roll, &pitch);
 */
#ifndef ECOMPASS_CALIBRATION_H
#define ECOMPASS_CALIBRATION_H

#include "ecompass.h"

#define ECOMPASS_CAL_MAG_UNITS "gauss"
#define ECOMPASS_CAL_ACCEL_CONVENTION ECOMPASS_SPECIFIC_FORCE
#define ECOMPASS_CAL_FRAME ECOMPASS_Z_DOWN
#define ECOMPASS_CAL_FIELD_STRENGTH 0.5f  /* |m| after calibration, gauss */

/* body[i] = sign * raw[|code| - 1] (from mag_axes y,x,-z and accel_axes x,-y,-z) */
static const signed char ECOMPASS_MAG_AXES[3] = {2, 1, -3};
static const signed char ECOMPASS_ACCEL_AXES[3] = {1, -2, -3};

static const ecompass_calibration ECOMPASS_CALIBRATION = {
    {0.12f, -0.05f, 0.3f},
    {1.0486771861408273f, -0.014386155793919119f, -0.028666142091414586f,
     0.05655767348001995f, 0.9698105088247738f, 0.020820824568676358f,
     0.008797092604048984f, 0.038217999614141206f, 1.0098736285109515f}
};

#endif /* ECOMPASS_CALIBRATION_H */
