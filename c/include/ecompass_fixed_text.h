/*
 * Fixed-decimal CSV text of float64 columns for hosts (the Python package's
 * writer, ecompass.write_columns, loads it through ctypes with the column
 * kernels). Not part of the firmware library.
 *
 * Each value is written as printf("%.<p>f") writes it, by the method of the
 * numpy writer: |x| 10^p rounded to an integer (rint), except where the
 * product lies within rounding of a half-way point, where snprintf decides
 * the last digit. NaN is "nan", infinities "inf" and "-inf"; a value with
 * the sign bit set (also -0.0) gets its "-".
 */
#ifndef ECOMPASS_FIXED_TEXT_H
#define ECOMPASS_FIXED_TEXT_H

#include <stddef.h>

#ifdef __cplusplus
extern "C" {
#endif

/* Largest decimals the kernel takes (10^p is an exact double up to 22). */
#define ECOMPASS_FIXED_MAX_DECIMALS 17

/* Bytes that one field of `decimals` decimals may take, its separator included. */
#define ECOMPASS_FIXED_FIELD_MAX(decimals) ((decimals) + 1 > 16 ? (decimals) + 4 : 19)

/* Bytes past the last field that the kernel may write over (and leave undefined). */
#define ECOMPASS_FIXED_SLACK 8

/* Rows 0..n-1 of `ncol` contiguous columns cols[c] with decimals[c] each,
 * values separated by ',' and rows ended by '\n', into `out` (at least
 * n * sum of ECOMPASS_FIXED_FIELD_MAX(decimals[c]) + ECOMPASS_FIXED_SLACK bytes). Returns the bytes
 * written, or -1 when a finite |x| 10^p reaches 2^52 (no longer an exact
 * integer) or a decimals value is outside 0..ECOMPASS_FIXED_MAX_DECIMALS:
 * the caller then formats the block another way. */
ptrdiff_t ecompass_fixed_csv(size_t n, size_t ncol, const double *const *cols, const int *decimals, char *out);

#ifdef __cplusplus
}
#endif

#endif
