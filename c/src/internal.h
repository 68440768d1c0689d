/* Shared constants of the ecompass C library (not part of the API). */
#ifndef ECOMPASS_INTERNAL_H
#define ECOMPASS_INTERNAL_H

#define ECOMPASS_DEG_PER_RAD 57.295779513082321f

/* The body-frame down direction: the accelerometer with its sign made "down". */
static inline void ecompass_down(const float accel[3], int specific_force, float d[3])
{
    const float s = specific_force ? -1.0f : 1.0f;
    d[0] = s * accel[0];
    d[1] = s * accel[1];
    d[2] = s * accel[2];
}

#endif
