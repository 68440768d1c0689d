/*
 * Benchmark loop for callgrind: N heading updates (ecompass_update =
 * apply + heading) over 64 precomputed samples. Run it with N and with 0;
 * the difference in instructions divided by N is the cost of one update
 * (including a few instructions of loop overhead).
 *
 * Usage: ecompass_bench N [update|apply|heading|rollpitch]
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "ecompass.h"

#define SAMPLES 64

static const ecompass_calibration CAL = {
    {0.12f, -0.05f, 0.3f},
    {1.05f, 0.02f, -0.01f, 0.02f, 0.97f, 0.03f, -0.01f, 0.03f, 1.01f}};

int main(int argc, char **argv)
{
    const long n = argc > 1 ? strtol(argv[1], NULL, 10) : 1000000L;
    const char *what = argc > 2 ? argv[2] : "update";
    float acc[SAMPLES][3], mag[SAMPLES][3];
    for (int i = 0; i < SAMPLES; i++) {
        const float a = 0.1f * (float)i, b = 0.37f * (float)i;
        acc[i][0] = 0.2f * sinf(a);
        acc[i][1] = 0.3f * cosf(b);
        acc[i][2] = -0.9f;
        mag[i][0] = 0.2f * cosf(b) + 0.12f;
        mag[i][1] = 0.2f * sinf(b) - 0.05f;
        mag[i][2] = 0.4f + 0.3f;
    }
    float sum = 0.0f, out[3], roll, pitch;
    if (strcmp(what, "apply") == 0) {
        for (long k = 0; k < n; k++) {
            ecompass_apply(&CAL, mag[k & (SAMPLES - 1)], out);
            sum += out[0];
        }
    } else if (strcmp(what, "heading") == 0) {
        for (long k = 0; k < n; k++) {
            sum += ecompass_heading_deg(acc[k & (SAMPLES - 1)], mag[k & (SAMPLES - 1)], ECOMPASS_SPECIFIC_FORCE);
        }
    } else if (strcmp(what, "rollpitch") == 0) {
        for (long k = 0; k < n; k++) {
            ecompass_roll_pitch_deg(acc[k & (SAMPLES - 1)], ECOMPASS_SPECIFIC_FORCE, ECOMPASS_Z_DOWN, &roll, &pitch);
            sum += roll + pitch;
        }
    } else {
        for (long k = 0; k < n; k++) {
            sum += ecompass_update(&CAL, acc[k & (SAMPLES - 1)], mag[k & (SAMPLES - 1)], ECOMPASS_SPECIFIC_FORCE);
        }
    }
    printf("%s x %ld: checksum %.3f\n", what, n, (double)sum);
    return 0;
}
