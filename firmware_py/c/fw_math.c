/* Deterministic sin/cos kernels of the firmware: see fw_math.h.  Mirrored by firmware_py/fw_math.py. */
#include <math.h>

#include "fw_math.h"

#ifndef FW_BUILD_FX32
/* pi/2 = P1 + P2 + P3 in float: P1 has 8 significant bits, so k P1 is exact for |k| < 2^16 (|x| < 1e5) */
#define F_P1 1.5703125f
#define F_P2 4.837512969970703125e-4f
#define F_P3 7.54978995489188216e-8f
#define F_2_PI 0.636619772f            /* 2 / pi */
#define F_TWO_PI 6.28318548f            /* 2 pi rounded to float: the period of the fmodf pre-reduction */
/* cephes sinf/cosf on [-pi/4, pi/4] */
#define F_S1 -1.6666654611e-1f
#define F_S2 8.3321608736e-3f
#define F_S3 -1.9515295891e-4f
#define F_C1 4.166664568298827e-2f
#define F_C2 -1.388731625493765e-3f
#define F_C3 2.443315711809948e-5f

void fw_sincosf(float x, float *s, float *c)
{
    if (!(fabsf(x) <= 1e5f)) {
        if (!isfinite(x)) {
            *s = x - x;                     /* NaN for inf and NaN */
            *c = *s;
            return;
        }
        x = fmodf(x, F_TWO_PI);             /* exact: keeps k P1 exact below */
    }
    const float k = floorf(x * F_2_PI + 0.5f);
    const int q = (int)k & 3;
    const float r = ((x - k * F_P1) - k * F_P2) - k * F_P3;
    const float z = r * r;
    const float sp = r + (z * r) * ((F_S3 * z + F_S2) * z + F_S1);
    const float cp = ((((F_C3 * z + F_C2) * z + F_C1) * z) * z - 0.5f * z) + 1.0f;
    switch (q) {
    case 0: *s = sp; *c = cp; break;
    case 1: *s = cp; *c = -sp; break;
    case 2: *s = -sp; *c = -cp; break;
    default: *s = -cp; *c = sp; break;
    }
}

float fw_sinf(float x) { float s, c; fw_sincosf(x, &s, &c); return s; }
float fw_cosf(float x) { float s, c; fw_sincosf(x, &s, &c); return c; }
#endif
