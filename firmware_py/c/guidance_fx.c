/* Integer-only guidance of the fx32 build (guidance_fx.h): firmware_py/guidance/fx.py operation for operation.
 *
 * sincos: k = round(a 2/pi), r = a - k pi/2 exactly at Q60, Taylor series of sin (to r^11) and cos (to r^12) in
 * Q33/Q32 with Horner, each result rounded once to Q30, the quadrant k mod 4.  wrap_pi: exact reduction by 2 pi held
 * at Q60.  reference_at: the arc as a chord, u dt sinc(r dt / 2) along the mid heading (exact at r dt = 0: the
 * straight line).  Every product int32 x int32 -> int64 (one int32 x int64 product split in two, mul_w64);
 * rounding to nearest, ties toward +inf (fx_rshr); saturation at the word range.
 */
#include "guidance_fx.h"

/* constants, rounded to nearest from 100 digits of pi (tests/test_guidance_fx.py recomputes them) */
#define PIO2_60 INT64_C(1811004864519280711)     /* pi/2 2^60: 5 pi/2 2^60 < 2^63 */
#define TWO_OVER_PI_Q30 INT64_C(683565276)       /* 2/pi 2^30 */
#define TWO_PI_HI INT64_C(1686629713)            /* 2 pi 2^28, integer part; 2 pi 2^60 = HI 2^32 + LO */
#define TWO_PI_LO INT64_C(280256794)
#define A_MAX (INT64_C(1) << 61)                 /* wrap's input clamp */
#define Q31_ONE (INT64_C(1) << 31)

/* Taylor coefficients: sin r = r (1 + z Ps(z)), Ps in Q33; cos r = 1 + z Pc(z), Pc in Q32; z = r^2 in Q31 */
#define S1 INT64_C(-1431655765)
#define S2 INT64_C(71582788)
#define S3 INT64_C(-1704352)
#define S4 INT64_C(23672)
#define S5 INT64_C(-215)
#define C1 INT64_C(-2147483648)
#define C2 INT64_C(178956971)
#define C3 INT64_C(-5965232)
#define C4 INT64_C(106522)
#define C5 INT64_C(-1184)
#define C6 INT64_C(9)

/* shifts between formats (guidance/fx.py's _S_*) */
#define S_K (FX_F_ANGLE_RAD + 30)
#define S_R 29
#define S_DT_PSI (FX_F_RATE_RPS + FX_F_TIME_S - FX_F_ANGLE_RAD)
#define S_H_Q31 (FX_F_RATE_RPS + FX_F_TIME_S + 1 - 31)
#define H_SERIES (INT64_C(3) << (FX_F_RATE_RPS + FX_F_TIME_S + 1 - 2))
#define S_POS (FX_F_SPEED_FPS + FX_F_TIME_S - FX_F_POS_FT)
#define S_DEPTH (FX_F_SPEED_FPS + FX_F_TIME_S - FX_F_DEPTH_FT)
#define S_U_KX (FX_F_SPEED_FPS + FX_F_UNIT - FX_F_GAIN - FX_F_POS_FT)
#define KXE_MAX (INT64_C(1) << (FX_F_GAIN + FX_F_POS_FT + 8))
#define S_INNER (FX_F_GAIN + FX_F_UNIT - FX_F_GAIN - FX_F_POS_FT)
#define INNER_MAX ((INT64_C(1) << 62) - 1)
#define S_R_CMD (FX_F_SPEED_FPS + FX_F_GAIN + FX_F_POS_FT - FX_F_RATE_RPS)
#define S_ZD (FX_F_GAIN + FX_F_DEPTH_FT - FX_F_SPEED_FPS)

/* z Ps(z) in Q33 (z = r^2 in Q31) */
static int64_t sin_series(int64_t z)
{
    int64_t p = S4 + fx_rshr(S5 * z, 31);
    p = S3 + fx_rshr(p * z, 31);
    p = S2 + fx_rshr(p * z, 31);
    p = S1 + fx_rshr(p * z, 31);
    return fx_rshr(p * z, 31);
}

void gfx_sincos(int32_t a, int32_t *s_out, int32_t *c_out)
{
    const int64_t k = fx_rshr((int64_t)a * TWO_OVER_PI_Q30, S_K);
    const int64_t r60 = (int64_t)a * (INT64_C(1) << 32) - k * PIO2_60;
    const int64_t r31 = fx_rshr(r60, S_R);
    const int64_t z = fx_rshr(r31 * r31, 31);
    const int32_t s = (int32_t)fx_rshr(r60 + fx_rshr(r31 * sin_series(z), 4), 30);
    int32_t c;
    int64_t p = C5 + fx_rshr(C6 * z, 31);
    p = C4 + fx_rshr(p * z, 31);
    p = C3 + fx_rshr(p * z, 31);
    p = C2 + fx_rshr(p * z, 31);
    p = C1 + fx_rshr(p * z, 31);
    c = (int32_t)fx_rshr((INT64_C(1) << 62) + fx_rshr(p * z, 1), 32);
    switch ((int)(k & 3)) {
    case 0: *s_out = s; *c_out = c; break;
    case 1: *s_out = c; *c_out = -s; break;
    case 2: *s_out = -s; *c_out = -c; break;
    default: *s_out = -c; *c_out = s; break;
    }
}

/* the word nearest a - n 2 pi */
static int64_t wrap_residue(int64_t a, int64_t n)
{
    return a - n * TWO_PI_HI + fx_rshr(-n * TWO_PI_LO, 32);
}

int32_t gfx_wrap_pi(int64_t a)
{
    int64_t n, w, num;
    if (a > A_MAX) a = A_MAX;
    else if (a < -A_MAX) a = -A_MAX;
    num = a + GFX_PI_W;
    n = num / TWO_PI_HI;                     /* truncates: floor for a negative inexact quotient */
    if (num % TWO_PI_HI != 0 && num < 0) n -= 1;
    w = wrap_residue(a, n);
    if (w >= GFX_PI_W) w = wrap_residue(a, n + 1);
    else if (w < -GFX_PI_W) w = wrap_residue(a, n - 1);
    return (int32_t)w;
}

int32_t gfx_hypot(int32_t dx, int32_t dy)
{
    const uint64_t v = (uint64_t)((int64_t)dx * dx) + (uint64_t)((int64_t)dy * dy);
    uint64_t r = fx_isqrt64(v);
    if (v - r * r > r) r += 1;               /* sqrt >= r + 1/2 (no tie for an integer v) */
    return r > (uint64_t)FX_MAX ? FX_MAX : (int32_t)r;
}

/* round(w v 2^-s) exactly, int32 w, |v| < 2^62, 31 <= s <= 62: v = vh 2^31 + vl, two int32 x int32 products */
static int64_t mul_w64(int32_t w, int64_t v, int s)
{
    const int64_t vh = v >> 31, vl = v & INT64_C(0x7FFFFFFF);
    const int64_t a = (int64_t)w * vh, b = (int64_t)w * vl;
    const int sp = s - 31;
    return (a >> sp) + fx_rshr((a & ((INT64_C(1) << sp) - 1)) * Q31_ONE + b, s);
}

/* sinc(h) at Q31 of h = r dt / 2 given as the exact r_q dt_q (h at Q42) */
static int64_t sinc_q31(int64_t rdt)
{
    int64_t h;
    int32_t s, c;
    if (-H_SERIES < rdt && rdt < H_SERIES) {
        h = fx_rshr(rdt, S_H_Q31);
        return Q31_ONE + fx_rshr(sin_series(fx_rshr(h * h, 31)), 2);
    }
    h = fx_rshr(rdt, S_DT_PSI + 1);
    gfx_sincos(gfx_wrap_pi(h), &s, &c);
    return fx_div((int64_t)s * (INT64_C(1) << (31 + FX_F_ANGLE_RAD - FX_F_UNIT)), h);
}

int gfx_reference_at(const int32_t *seg_q, int n_seg, int32_t t_q, int32_t out[7])
{
    int i = 0;
    const int32_t *row;
    int64_t dt, rdt, sinc;
    int32_t u, r, zd, psi, sm, cm, vx, vy;
    while (i + 1 < n_seg && t_q >= seg_q[(i + 1) * VEH_SEG_COLS]) i++;
    row = seg_q + i * VEH_SEG_COLS;
    dt = (int64_t)t_q - row[0];
    u = row[5];
    r = row[6];
    zd = row[7];
    if (dt < 0) {                            /* before the mission's first time: wait at the start */
        dt = 0; u = 0; r = 0; zd = 0;
    } else if (dt > FX_MAX) {
        dt = FX_MAX;
    }
    psi = row[4];
    rdt = (int64_t)r * dt;                   /* Q41, exact */
    out[3] = gfx_wrap_pi(psi + fx_rshr(rdt, S_DT_PSI));
    gfx_sincos(gfx_wrap_pi(psi + fx_rshr(rdt, S_DT_PSI + 1)), &sm, &cm);
    sinc = sinc_q31(rdt);
    vx = fx_sat(fx_rshr((int64_t)u * fx_rshr(sinc * cm, 31), FX_F_UNIT));
    vy = fx_sat(fx_rshr((int64_t)u * fx_rshr(sinc * sm, 31), FX_F_UNIT));
    out[0] = fx_sat(row[1] + fx_rshr((int64_t)vx * dt, S_POS));
    out[1] = fx_sat(row[2] + fx_rshr((int64_t)vy * dt, S_POS));
    out[2] = fx_sat(row[3] + fx_rshr((int64_t)zd * dt, S_DEPTH));
    out[4] = u;
    out[5] = r;
    out[6] = zd;
    return i;
}

void gfx_error_posture(int32_t x, int32_t y, int32_t z, int32_t psi, int32_t ref_x, int32_t ref_y, int32_t ref_z,
                       int32_t ref_psi, int32_t r0, int32_t out[4])
{
    int32_t sr, cr, s, c, dx, dy;
    gfx_sincos(ref_psi, &sr, &cr);
    dx = fx_sat((int64_t)ref_x - x - fx_rshr((int64_t)r0 * cr, FX_F_UNIT));
    dy = fx_sat((int64_t)ref_y - y - fx_rshr((int64_t)r0 * sr, FX_F_UNIT));
    gfx_sincos(psi, &s, &c);
    out[0] = fx_sat(fx_rshr((int64_t)c * dx + (int64_t)s * dy, FX_F_UNIT));
    out[1] = fx_sat(fx_rshr((int64_t)c * dy - (int64_t)s * dx, FX_F_UNIT));
    out[2] = gfx_wrap_pi((int64_t)ref_psi - psi);
    out[3] = fx_sat((int64_t)ref_z - z);
}

void gfx_commands(const int32_t err[4], int32_t u_ref, int32_t r_ref, int32_t zdot_ref, int32_t kx, int32_t ky,
                  int32_t kpsi, int32_t kz, int32_t u_min, int32_t u_max, int32_t r_max, int32_t zdot_max,
                  int32_t out[3])
{
    int32_t spe, cpe, u, r, zd;
    int64_t kxe, inner;
    gfx_sincos(err[2], &spe, &cpe);
    kxe = (int64_t)kx * err[0];
    if (kxe > KXE_MAX) kxe = KXE_MAX;
    else if (kxe < -KXE_MAX) kxe = -KXE_MAX;
    u = fx_sat(fx_rshr((int64_t)u_ref * cpe + kxe * (INT64_C(1) << S_U_KX), FX_F_UNIT));
    inner = (int64_t)ky * err[1] + fx_rshr((int64_t)kpsi * spe, S_INNER);
    if (inner > INNER_MAX) inner = INNER_MAX;
    else if (inner < -INNER_MAX) inner = -INNER_MAX;
    r = fx_sat(r_ref + mul_w64(u_ref, inner, S_R_CMD));
    zd = fx_sat(zdot_ref + fx_rshr((int64_t)kz * err[3], S_ZD));
    out[0] = u < u_min ? u_min : (u > u_max ? u_max : u);
    out[1] = r < -r_max ? -r_max : (r > r_max ? r_max : r);
    out[2] = zd < -zdot_max ? -zdot_max : (zd > zdot_max ? zdot_max : zd);
}
