/*
 * Fixed-decimal CSV text (see include/ecompass_fixed_text.h).
 *
 * The same arithmetic as ecompass.write_columns' numpy writer, value by
 * value: y = |x| 10^p, q = rint(y), and snprintf for the products within
 * rounding of a half-way point. Build with -ffp-contract=off so that the
 * half-way test is evaluated as the numpy code evaluates it.
 */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include "ecompass_fixed_text.h"

static const double POW10[ECOMPASS_FIXED_MAX_DECIMALS + 1] = {
    1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10, 1e11, 1e12, 1e13, 1e14, 1e15, 1e16, 1e17};

static const char PAIRS[] =
    "00010203040506070809101112131415161718192021222324252627282930313233343536373839"
    "40414243444546474849505152535455565758596061626364656667686970717273747576777879"
    "8081828384858687888990919293949596979899";

/* 2^52: beyond it the scaled value is no longer an exact float64 integer. */
#define EXACT 4503599627370496.0

/* The decimal digits of v (no leading zeros; "0" for 0). Below 10^8 on a
 * little-endian machine the digits are made without branches on their count
 * (the heading's angles have 1 to 3, at random), in one 64-bit word: 8 are
 * formed, shifted so that the last `nd` come first, 8 bytes are stored and
 * `o` moves on by nd; the bytes beyond are written over by what follows
 * (the caller leaves ECOMPASS_FIXED_SLACK bytes at the end of the buffer). */
static char *put_integer(char *o, uint64_t v)
{
#if defined(__BYTE_ORDER__) && __BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__
    if (v < 100000000u) {
        const uint32_t w = (uint32_t)v;
        uint16_t p0, p1, p2, p3;
        memcpy(&p0, PAIRS + 2 * (w / 1000000u), 2);
        memcpy(&p1, PAIRS + 2 * (w / 10000u % 100u), 2);
        memcpy(&p2, PAIRS + 2 * (w / 100u % 100u), 2);
        memcpy(&p3, PAIRS + 2 * (w % 100u), 2);
        const int nd = 1 + (w >= 10u) + (w >= 100u) + (w >= 1000u) + (w >= 10000u) + (w >= 100000u) +
                       (w >= 1000000u) + (w >= 10000000u);
        const uint64_t word = (uint64_t)p0 | (uint64_t)p1 << 16 | (uint64_t)p2 << 32 | (uint64_t)p3 << 48;
        const uint64_t first = word >> (8 * (8 - nd));
        memcpy(o, &first, 8);
        return o + nd;
    }
#endif
    char b[20];
    char *const e = b + sizeof b;
    char *s = e;
    while (v >= 100u) {
        const unsigned r = (unsigned)(v % 100u);
        v /= 100u;
        s -= 2;
        memcpy(s, PAIRS + 2 * r, 2);
    }
    if (v >= 10u) {
        s -= 2;
        memcpy(s, PAIRS + 2 * v, 2);
    } else {
        *--s = (char)('0' + (int)v);
    }
    memcpy(o, s, (size_t)(e - s));
    return o + (e - s);
}

/* Exactly p digits of f < 10^p, zero-padded on the left. */
static char *put_fraction(char *o, uint64_t f, int p)
{
    char *const e = o + p;
    char *s = e;
    while (s - o >= 2) {
        const unsigned r = (unsigned)(f % 100u);
        f /= 100u;
        s -= 2;
        memcpy(s, PAIRS + 2 * r, 2);
    }
    if (s > o)
        *--s = (char)('0' + (int)(f % 10u));
    return e;
}

/* v / 10^p (returned) and v % 10^p, with a constant divisor in each case
 * (a multiplication, where a division by a variable is tens of cycles). */
static uint64_t split_decimals(uint64_t v, int p, uint64_t *fraction)
{
    switch (p) {
    case 1: *fraction = v % 10ull; return v / 10ull;
    case 2: *fraction = v % 100ull; return v / 100ull;
    case 3: *fraction = v % 1000ull; return v / 1000ull;
    case 4: *fraction = v % 10000ull; return v / 10000ull;
    case 5: *fraction = v % 100000ull; return v / 100000ull;
    case 6: *fraction = v % 1000000ull; return v / 1000000ull;
    case 7: *fraction = v % 10000000ull; return v / 10000000ull;
    case 8: *fraction = v % 100000000ull; return v / 100000000ull;
    case 9: *fraction = v % 1000000000ull; return v / 1000000000ull;
    case 10: *fraction = v % 10000000000ull; return v / 10000000000ull;
    case 11: *fraction = v % 100000000000ull; return v / 100000000000ull;
    case 12: *fraction = v % 1000000000000ull; return v / 1000000000000ull;
    case 13: *fraction = v % 10000000000000ull; return v / 10000000000000ull;
    case 14: *fraction = v % 100000000000000ull; return v / 100000000000000ull;
    case 15: *fraction = v % 1000000000000000ull; return v / 1000000000000000ull;
    case 16: *fraction = v % 10000000000000000ull; return v / 10000000000000000ull;
    case 17: *fraction = v % 100000000000000000ull; return v / 100000000000000000ull;
    default: *fraction = 0; return v;
    }
}

/* One field at `o`; returns the end, or NULL for a value too large for the integer path. */
static char *put_fixed(char *o, double x, int p, double scale)
{
    if (!isfinite(x)) {
        if (x != x) {
            memcpy(o, "nan", 3);
            return o + 3;
        }
        if (x > 0) {
            memcpy(o, "inf", 3);
            return o + 3;
        }
        memcpy(o, "-inf", 4);
        return o + 4;
    }
    const double a = fabs(x);
    const double y = a * scale;
    if (!(y < EXACT))
        return NULL;
    /* 0 <= y < 2^52: truncation is floor, and adding and taking away 2^52
     * rounds to the nearest integer, ties to even, as rint (exactly). */
    const double fl = (double)(int64_t)y;
    uint64_t v = (uint64_t)((y + EXACT) - EXACT);
    /* Near a half-way point the rounded product may round the other way
     * from the exact decimal value: printf decides (as the numpy writer). */
    if (fabs(y - fl - 0.5) <= y * 4.5e-16 + 1e-300) {
        char buf[64];
        snprintf(buf, sizeof buf, "%.*f", p, a);
        v = 0;
        for (const char *c = buf; *c; c++)
            if (*c != '.')
                v = v * 10u + (uint64_t)(*c - '0');
    }
    *o = '-';                  /* kept only for a negative value (no branch on the sign) */
    o += signbit(x) != 0;
    uint64_t fraction;
    o = put_integer(o, split_decimals(v, p, &fraction));
    if (p) {
        *o++ = '.';
        o = put_fraction(o, fraction, p);
    }
    return o;
}

ptrdiff_t ecompass_fixed_csv(size_t n, size_t ncol, const double *const *cols, const int *decimals, char *out)
{
    for (size_t c = 0; c < ncol; c++)
        if (decimals[c] < 0 || decimals[c] > ECOMPASS_FIXED_MAX_DECIMALS)
            return -1;
    char *o = out;
    for (size_t i = 0; i < n; i++) {
        for (size_t c = 0; c < ncol; c++) {
            o = put_fixed(o, cols[c][i], decimals[c], POW10[decimals[c]]);
            if (o == NULL)
                return -1;
            *o++ = c + 1 < ncol ? ',' : '\n';
        }
    }
    return o - out;
}
