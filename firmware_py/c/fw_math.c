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

#ifndef FW_BUILD_F32
/* pi/2 = P1 + P2 + P3 (fdlibm's pio2_1, pio2_2: 33 bits each, so k P1, k P2 exact for |k| < 2^20, i.e.
 * |x| <= 1e6; pio2_2t) */
#define D_P1 1.57079632673412561417e+00
#define D_P2 6.07710050630396597660e-11
#define D_P3 2.02226624879595063154e-21
#define D_2_PI 6.36619772367581382433e-01
#define D_TWO_PI 6.28318530717958647692
/* fdlibm __kernel_sin / __kernel_cos on [-pi/4, pi/4] (no tail) */
#define D_S1 -1.66666666666666324348e-01
#define D_S2 8.33333333332248946124e-03
#define D_S3 -1.98412698298579493134e-04
#define D_S4 2.75573137070700676789e-06
#define D_S5 -2.50507602534068634195e-08
#define D_S6 1.58969099521155010221e-10
#define D_C1 4.16666666666666019037e-02
#define D_C2 -1.38888888888741095749e-03
#define D_C3 2.48015872894767294178e-05
#define D_C4 -2.75573143513906633035e-07
#define D_C5 2.08757232129817482790e-09
#define D_C6 -1.13596475577881948265e-11

void fw_sincos(double x, double *s, double *c)
{
    if (!(fabs(x) <= 1e6)) {
        if (!isfinite(x)) {
            *s = x - x;
            *c = *s;
            return;
        }
        x = fmod(x, D_TWO_PI);
    }
    const double k = floor(x * D_2_PI + 0.5);
    const int q = (int)k & 3;
    const double r = ((x - k * D_P1) - k * D_P2) - k * D_P3;
    const double z = r * r;
    const double sp = r + (z * r) * (D_S1 + z * (D_S2 + z * (D_S3 + z * (D_S4 + z * (D_S5 + z * D_S6)))));
    const double rc = z * (D_C1 + z * (D_C2 + z * (D_C3 + z * (D_C4 + z * (D_C5 + z * D_C6)))));
    const double hz = 0.5 * z, w = 1.0 - hz;
    const double cp = w + (((1.0 - w) - hz) + z * rc);
    switch (q) {
    case 0: *s = sp; *c = cp; break;
    case 1: *s = cp; *c = -sp; break;
    case 2: *s = -sp; *c = -cp; break;
    default: *s = -cp; *c = sp; break;
    }
}

double fw_sin(double x) { double s, c; fw_sincos(x, &s, &c); return s; }
double fw_cos(double x) { double s, c; fw_sincos(x, &s, &c); return c; }
#endif
