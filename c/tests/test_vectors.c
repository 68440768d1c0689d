/*
 * The C library against the shared test vectors written by Python
 * (python -m ecompass.export.vectors): every row's calibrated field,
 * heading, roll and pitch must agree with ecompass's float64 values, the
 * angles to 0.01 deg. The calibration comes from the exported header.
 *
 * Usage: ecompass_tests vectors.csv. Prints "N passed, M failed".
 *
 * Built with -DECOMPASS_FAST_ATAN2 (ecompass_tests_fast) it checks the
 * library's atan2 approximation too: a sweep of 10^6 level headings must
 * agree with the float64 atan2 of the same float inputs to FAST_TOL_DEG.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "ecompass.h"
#include "ecompass_calibration.h"

#define ANGLE_TOL_DEG 0.01
#define FIELD_RTOL 1e-5
/* Documented bound of the fast atan2 build (measured: 6.8e-4 deg). */
#define FAST_TOL_DEG 0.001
#define PI_D 3.14159265358979323846

static int passed, failed;
static double max_heading_diff, max_angle_diff;

static void check(int ok, const char *what, const char *name, double got, double want)
{
    if (ok) {
        passed++;
    } else {
        failed++;
        printf("FAIL %s %s: got %.9g, want %.9g\n", name, what, got, want);
    }
}

/* Angles compare on the circle; NaN must match NaN. */
static void check_angle(const char *what, const char *name, float got, double want)
{
    if (isnan(want) || isnan(got)) {
        check(isnan(want) && isnan(got), what, name, (double)got, want);
        return;
    }
    double diff = fmod(fabs((double)got - want), 360.0);
    if (diff > 180.0) {
        diff = 360.0 - diff;
    }
    if (strcmp(what, "heading") == 0 && diff > max_heading_diff) {
        max_heading_diff = diff;
    }
    if (diff > max_angle_diff) {
        max_angle_diff = diff;
    }
    check(diff <= ANGLE_TOL_DEG, what, name, (double)got, want);
}

static void check_field(const char *name, const float got[3], const double want[3])
{
    double err = 0.0, size = 0.0;
    for (int i = 0; i < 3; i++) {
        err += ((double)got[i] - want[i]) * ((double)got[i] - want[i]);
        size += want[i] * want[i];
    }
    check(sqrt(err) <= FIELD_RTOL * sqrt(size) + 1e-7, "calibrated field", name, sqrt(err), sqrt(size));
}

/* The unit tests that need no vectors. */
static void unit_tests(void)
{
    const signed char swap[3] = {2, 1, -3};
    const signed char bad[3] = {1, 0, 4};
    float v[3] = {1.0f, 2.0f, 3.0f};
    ecompass_remap(swap, v, v); /* in place */
    check(v[0] == 2.0f && v[1] == 1.0f && v[2] == -3.0f, "remap", "y,x,-z", (double)v[0], 2.0);
    ecompass_remap(bad, v, v);
    check(!isnan(v[0]) && isnan(v[1]) && isnan(v[2]), "remap invalid code", "1,0,4", (double)v[1], NAN);
    check_angle("true heading", "wrap up", ecompass_true_heading_deg(350.0f, 15.0f), 5.0);
    check_angle("true heading", "wrap down", ecompass_true_heading_deg(5.0f, -15.0f), 350.0);
    float h = ecompass_true_heading_deg(-1e-6f, 0.0f);
    check(h >= 0.0f && h < 360.0f, "true heading range", "-tiny", (double)h, 0.0);
    const float level[3] = {0.0f, 0.0f, 1.0f}, north[3] = {0.3f, 0.0f, 0.4f};
    check_angle("heading", "level north", ecompass_heading_deg(level, north, ECOMPASS_GRAVITY), 0.0);
    const float east[3] = {0.0f, -0.3f, 0.4f};
    check_angle("heading", "level east", ecompass_heading_deg(level, east, ECOMPASS_GRAVITY), 90.0);
    check_angle("heading", "mirrored sign", ecompass_heading_deg(level, east, ECOMPASS_SPECIFIC_FORCE), 270.0);
    const float zero[3] = {0.0f, 0.0f, 0.0f};
    check_angle("heading", "zero accel", ecompass_heading_deg(zero, north, ECOMPASS_GRAVITY), NAN);
    check_angle("pitch", "zero accel", ecompass_pitch_deg(zero, ECOMPASS_GRAVITY), NAN);
    const float down_field[3] = {0.0f, 0.0f, 0.45f};
    check_angle("heading", "field parallel to gravity", ecompass_heading_deg(level, down_field, ECOMPASS_GRAVITY), NAN);
    const float nose_up[3] = {1.0f, 0.0f, 0.0f}; /* specific force: body x points up */
    check_angle("heading", "x vertical", ecompass_heading_deg(nose_up, north, ECOMPASS_SPECIFIC_FORCE), NAN);
    check_angle("pitch", "x vertical", ecompass_pitch_deg(nose_up, ECOMPASS_SPECIFIC_FORCE), 90.0);
    const float inf[3] = {INFINITY, 0.0f, 1.0f}, nan3[3] = {NAN, 0.0f, 1.0f};
    check_angle("heading", "infinite accel", ecompass_heading_deg(inf, north, ECOMPASS_GRAVITY), NAN);
    check_angle("heading", "NaN field", ecompass_heading_deg(level, nan3, ECOMPASS_GRAVITY), NAN);
    check_angle("roll", "infinite accel", ecompass_roll_deg(inf, ECOMPASS_GRAVITY, ECOMPASS_Z_DOWN), NAN);
}

#ifdef ECOMPASS_FAST_ATAN2
/* Level sensor, field (cos h, -sin h, 0.4): the heading is h. */
static void fast_atan2_sweep(void)
{
    const float level[3] = {0.0f, 0.0f, 1.0f};
    const long n = 1000000L;
    double worst = 0.0, worst_at = 0.0;
    for (long k = 0; k < n; k++) {
        const double want_h = 360.0 * (double)k / (double)n;
        const float m[3] = {(float)(0.3 * cos(want_h * PI_D / 180.0)), (float)(-0.3 * sin(want_h * PI_D / 180.0)),
                            0.4f};
        /* Reference: float64 atan2 of the very floats the library sees. */
        double ref = atan2(-(double)m[1], (double)m[0]) * 180.0 / PI_D;
        if (ref < 0.0) {
            ref += 360.0;
        }
        const float got = ecompass_heading_deg(level, m, ECOMPASS_GRAVITY);
        double diff = fmod(fabs((double)got - ref), 360.0);
        if (diff > 180.0) {
            diff = 360.0 - diff;
        }
        if (!(diff <= worst)) {
            worst = isnan(diff) ? INFINITY : diff;
            worst_at = want_h;
        }
    }
    printf("fast atan2: max |heading error| %.2e deg over %ld level headings (at %.4f deg; bound %g)\n", worst, n,
           worst_at, FAST_TOL_DEG);
    check(worst <= FAST_TOL_DEG, "fast atan2 sweep", "level headings", worst, FAST_TOL_DEG);
}
#endif

/* Split a CSV line in place; returns the number of fields. */
static int split(char *line, char **fields, int max)
{
    int n = 0;
    char *p = line;
    while (n < max) {
        fields[n++] = p;
        p = strchr(p, ',');
        if (!p) {
            break;
        }
        *p++ = '\0';
    }
    return n;
}

int main(int argc, char **argv)
{
    if (argc < 2) {
        fprintf(stderr, "usage: %s vectors.csv\n", argv[0]);
        return 2;
    }
    FILE *f = fopen(argv[1], "r");
    if (!f) {
        fprintf(stderr, "%s: cannot open\n", argv[1]);
        return 2;
    }
    unit_tests();
#ifdef ECOMPASS_FAST_ATAN2
    fast_atan2_sweep();
#endif
    char line[1024];
    char *col[32];
    int rows = 0;
    while (fgets(line, sizeof line, f)) {
        line[strcspn(line, "\r\n")] = '\0';
        if (line[0] == '\0' || line[0] == '#' || strncmp(line, "name,", 5) == 0) {
            continue; /* blank, comment, column names */
        }
        /* name,conv,frame,ax,ay,az,mx,my,mz,cx,cy,cz,heading_deg,roll_deg,pitch_deg */
        if (split(line, col, 32) != 15) {
            fprintf(stderr, "%s: row %d: expected 15 fields\n", argv[1], rows + 2);
            fclose(f);
            return 2;
        }
        const char *name = col[0];
        const ecompass_accel_convention conv =
            strcmp(col[1], "gravity") == 0 ? ECOMPASS_GRAVITY : ECOMPASS_SPECIFIC_FORCE;
        const ecompass_frame frame = strcmp(col[2], "z-up") == 0 ? ECOMPASS_Z_UP : ECOMPASS_Z_DOWN;
        float raw_acc[3], raw_mag[3], acc[3], mag[3], m[3];
        double want_m[3];
        for (int i = 0; i < 3; i++) {
            raw_acc[i] = strtof(col[3 + i], NULL);
            raw_mag[i] = strtof(col[6 + i], NULL);
            want_m[i] = strtod(col[9 + i], NULL);
        }
        const double want_h = strtod(col[12], NULL), want_r = strtod(col[13], NULL);
        const double want_p = strtod(col[14], NULL);
        /* As the exported header says: raw registers -> body axes, then calibrate. */
        ecompass_remap(ECOMPASS_MAG_AXES, raw_mag, mag);
        ecompass_remap(ECOMPASS_ACCEL_AXES, raw_acc, acc);
        ecompass_apply(&ECOMPASS_CALIBRATION, mag, m);
        check_field(name, m, want_m);
        check_angle("heading", name, ecompass_heading_deg(acc, m, conv), want_h);
        const float h = ecompass_update(&ECOMPASS_CALIBRATION, acc, mag, conv);
        check_angle("update", name, h, want_h);
        float roll, pitch;
        ecompass_roll_pitch_deg(acc, conv, frame, &roll, &pitch);
        check_angle("roll", name, roll, want_r);
        check_angle("pitch", name, pitch, want_p);
        check_angle("roll_deg", name, ecompass_roll_deg(acc, conv, frame), want_r);
        check_angle("pitch_deg", name, ecompass_pitch_deg(acc, conv), want_p);
        rows++;
    }
    fclose(f);
    if (rows == 0) {
        fprintf(stderr, "%s: no vectors\n", argv[1]);
        return 2;
    }
    printf("%d vectors; max |heading diff| %.2e deg, max |angle diff| %.2e deg (tolerance %g)\n", rows,
           max_heading_diff, max_angle_diff, ANGLE_TOL_DEG);
    printf("%d passed, %d failed\n", passed, failed);
    return failed ? 1 : 0;
}
