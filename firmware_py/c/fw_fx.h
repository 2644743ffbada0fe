/* Fixed-point words of the integer-only firmware build (fx32): firmware_py/fx_words.py in C, bit for bit.
 *
 * A value is an int32 word q with a fraction length f known statically (value q 2^-f).  int32 words, int64
 * products and accumulators only: SMULL/SMLAL, 64-bit adds and shifts on a Cortex-M3; one 64-bit division
 * (fx_div: __aeabi_ldivmod there, an integer routine).  Rounding: nearest, ties toward +inf.  Saturation at
 * [FX_MIN, FX_MAX] = [-(2^31 - 1), 2^31 - 1]; FX_NAN = -2^31 is the one word no arithmetic produces: the
 * boundary marks a non-finite input with it.  No float or double anywhere (the host converts doubles in
 * Python: fx_words.fx_from_double / fx_to_double).  Arithmetic >> on signed values, as gcc defines it.
 */
#ifndef HOPFIELD_AUV_FW_FX_H
#define HOPFIELD_AUV_FW_FX_H

#include <stdint.h>

#define FX_MAX ((int32_t)2147483647)
#define FX_MIN ((int32_t)-2147483647)
#define FX_NAN ((int32_t)(-2147483647 - 1))

/* v (int64) saturated to [FX_MIN, FX_MAX] */
static inline int32_t fx_sat(int64_t v)
{
    return v > FX_MAX ? FX_MAX : (v < FX_MIN ? FX_MIN : (int32_t)v);
}

/* a 2^-s rounded to nearest, ties toward +inf (s <= 0: a; s >= 64: 0) */
static inline int64_t fx_rshr(int64_t a, int s)
{
    if (s <= 0) return a;
    if (s >= 64) return 0;
    return (a >> s) + ((a >> (s - 1)) & 1);
}

/* word q of fraction f_from as a word of fraction f_to: rounded or shifted left, saturated; FX_NAN stays */
static inline int32_t fx_rescale(int32_t q, int f_from, int f_to)
{
    const int d = f_to - f_from;
    if (q == FX_NAN) return FX_NAN;
    if (d >= 0) {
        if (q == 0) return 0;
        if (d >= 32) return q > 0 ? FX_MAX : FX_MIN;
        return fx_sat((int64_t)q * ((int64_t)1 << d));
    }
    return fx_sat(fx_rshr(q, -d));
}

/* round(a b 2^-s) saturated (exact int64 product; s = fa + fb - f_out) */
static inline int32_t fx_mul(int32_t a, int32_t b, int s)
{
    return fx_sat(fx_rshr((int64_t)a * (int64_t)b, s));
}

/* num / den to nearest, ties toward +inf: floor((2 num + den) / (2 den)), den made positive; den == 0: 0.
 * The caller keeps |num|, |den| < 2^61. */
static inline int64_t fx_div(int64_t num, int64_t den)
{
    int64_t n2, d2, q;
    if (den == 0) return 0;
    if (den < 0) { num = -num; den = -den; }
    n2 = 2 * num + den;
    d2 = 2 * den;
    q = n2 / d2;                         /* truncates toward zero: floor for a negative inexact quotient */
    if (n2 % d2 != 0 && n2 < 0) q -= 1;
    return q;
}

/* floor(sqrt(v)) of a uint64 (digit by digit: shifts, adds, compares) */
static inline uint32_t fx_isqrt64(uint64_t v)
{
    uint64_t r = 0, bit = (uint64_t)1 << 62;
    while (bit > v) bit >>= 2;
    while (bit) {
        if (v >= r + bit) { v -= r + bit; r = (r >> 1) + bit; }
        else r >>= 1;
        bit >>= 2;
    }
    return (uint32_t)r;
}

/* IEEE-754 binary32 bits of q 2^-f, nearest even (-62 <= f <= 62: a normal float or zero); FX_NAN: quiet NaN.
 * The fx32 build's float telemetry on the wire, with integer operations only. */
static inline uint32_t fx_to_f32_bits(int32_t q, int f)
{
    uint32_t sign, m, mant;
    int p;
    if (q == FX_NAN) return UINT32_C(0x7FC00000);
    if (q == 0) return 0;
    sign = q < 0 ? UINT32_C(0x80000000) : 0;
    m = q < 0 ? (uint32_t)(-(int64_t)q) : (uint32_t)q;
    p = 31 - __builtin_clz(m);           /* the leading bit (CLZ on a Cortex-M3) */
    if (p <= 23) {
        mant = m << (23 - p);
    } else {
        const int s = p - 23;
        const uint32_t rem = m & ((UINT32_C(1) << s) - 1), half = UINT32_C(1) << (s - 1);
        mant = m >> s;
        if (rem > half || (rem == half && (mant & 1u))) mant += 1;
        if (mant == (UINT32_C(1) << 24)) { mant >>= 1; p += 1; }
    }
    return sign | ((uint32_t)(p - f + 127) << 23) | (mant & UINT32_C(0x7FFFFF));
}

#endif
