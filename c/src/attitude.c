/*
 * Roll and pitch from the accelerometer, as ecompass.heading.roll_pitch_deg:
 * pitch = asin(-d_x / |d|), written as atan2(-d_x, hypot(d_y, d_z)) which
 * is the same angle and well conditioned near +-90 deg; roll = atan2(d_y, d_z)
 * in a z-down frame and atan2(-d_y, -d_z) in a z-up frame.
 */
#include <math.h>

#include "ecompass.h"
#include "internal.h"

void ecompass_roll_pitch_deg(const float accel[3], ecompass_accel_convention conv, ecompass_frame frame,
                             float *roll_deg, float *pitch_deg)
{
    float d[3];
    ecompass_down(accel, conv == ECOMPASS_SPECIFIC_FORCE, d);
    const float yz = d[1] * d[1] + d[2] * d[2];
    if (!(yz + d[0] * d[0] > 0.0f) || !(yz + d[0] * d[0] < INFINITY)) {
        *roll_deg = NAN;
        *pitch_deg = NAN;
        return;
    }
    const float s = frame == ECOMPASS_Z_UP ? -1.0f : 1.0f;
    *pitch_deg = atan2f(-d[0], sqrtf(yz)) * ECOMPASS_DEG_PER_RAD;
    *roll_deg = atan2f(s * d[1], s * d[2]) * ECOMPASS_DEG_PER_RAD;
}

float ecompass_roll_deg(const float accel[3], ecompass_accel_convention conv, ecompass_frame frame)
{
    float roll, pitch;
    ecompass_roll_pitch_deg(accel, conv, frame, &roll, &pitch);
    return roll;
}

float ecompass_pitch_deg(const float accel[3], ecompass_accel_convention conv)
{
    float roll, pitch;
    ecompass_roll_pitch_deg(accel, conv, ECOMPASS_Z_DOWN, &roll, &pitch);
    return pitch;
}
