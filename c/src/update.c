/* One heading update: calibrate the raw field, then the heading. */
#include "ecompass.h"

float ecompass_update(const ecompass_calibration *cal, const float accel[3], const float raw_mag[3],
                      ecompass_accel_convention conv)
{
    float m[3];
    ecompass_apply(cal, raw_mag, m);
    return ecompass_heading_deg(accel, m, conv);
}
