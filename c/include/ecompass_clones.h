/*
 * ECOMPASS_CLONES: build a host kernel for AVX-512 and AVX2 as well as the default, the best one
 * chosen at load time (x86-64 Linux with GCC or Clang; IEEE operations, so the same bits on every
 * variant). Define ECOMPASS_NO_CLONES to build the default only.
 */
#ifndef ECOMPASS_CLONES_H
#define ECOMPASS_CLONES_H

#if defined(__x86_64__) && defined(__linux__) && (defined(__GNUC__) || defined(__clang__)) && \
    !defined(ECOMPASS_NO_CLONES)
#define ECOMPASS_CLONES __attribute__((target_clones("avx512f", "avx2", "default")))
#else
#define ECOMPASS_CLONES
#endif

#endif
