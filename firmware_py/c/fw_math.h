/* Deterministic sine and cosine of the firmware (no libm difference between glibc, newlib and Python).
 *
 * Range reduction by the nearest multiple k of pi/2 (Cody-Waite: pi/2 in three parts, the first products
 * k P1 exact), then minimax polynomials on [-pi/4, pi/4] and the quadrant k mod 4.  Only + - * and exact
 * operations (floorf/floor, fmodf/fmod, the comparisons), no fused multiply-add (build with
 * -ffp-contract=off), so x86 hosts, a Cortex-M4F and a Cortex-M3 give the same bits, and so does the Python
 * mirror firmware_py/fw_math.py (operation by operation).
 *
 * fw_sincosf: single precision only, the f32 build (cephes sinf/cosf polynomials); |x| > 1e5 is first reduced
 * with fmodf by 2 pi (rounded to float), a non-finite x gives NaN.  Measured errors against Python's
 * math.sin/cos are in tests/test_fw_math.py.  The fx32 build is integer only: its sine and cosine are
 * guidance_fx.c's gfx_sincos, and with FW_BUILD_FX32 this file declares nothing. */
#ifndef HOPFIELD_AUV_FW_MATH_H
#define HOPFIELD_AUV_FW_MATH_H

#ifndef FW_BUILD_FX32
void fw_sincosf(float x, float *s, float *c);
float fw_sinf(float x);
float fw_cosf(float x);
#endif

#endif
