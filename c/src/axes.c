/* Signed axis permutations: sensor registers to body axes. */
#include <math.h>

#include "ecompass.h"

void ecompass_remap(const signed char axes[3], const float in[3], float out[3])
{
    const float v[3] = {in[0], in[1], in[2]}; /* in and out may alias */
    for (int i = 0; i < 3; i++) {
        const int code = axes[i];
        const int k = code < 0 ? -code : code;
        if (k < 1 || k > 3) {
            out[i] = NAN;
        } else {
            out[i] = code < 0 ? -v[k - 1] : v[k - 1];
        }
    }
}
