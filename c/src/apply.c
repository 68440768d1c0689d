/* Apply a calibration: m = M (raw - offset). */
#include "ecompass.h"

void ecompass_apply(const ecompass_calibration *cal, const float raw[3], float out[3])
{
    const float *m = cal->matrix;
    const float x = raw[0] - cal->offset[0];
    const float y = raw[1] - cal->offset[1];
    const float z = raw[2] - cal->offset[2];
    out[0] = m[0] * x + m[1] * y + m[2] * z;
    out[1] = m[3] * x + m[4] * y + m[5] * z;
    out[2] = m[6] * x + m[7] * y + m[8] * z;
}
