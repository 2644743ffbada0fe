/* c-fxW target (c-fx32): the fixed-point DAC channel of firmware_py/targets/fixed.py in C, bit-exact.
 *
 * Same algorithm and integer arithmetic as fixed.py with fixedpoint/kernels.py (per-element Q formats, W-bit words):
 * exact int64 products, nearest rounding (ties toward +inf: add half an LSB, arithmetic shift right),
 * saturation at the output word, never a wrap, every saturated element counted under its signal's name;
 * the implicit Hopfield step's LDL' solve in int64 with every left shift, sum and division numerator
 * saturated at the int64 rails (counted: ovf64), as fixed.py.  Integer-only: int64 products of 32-bit
 * words (SMULL/SMLAL), 64-bit adds, shifts and one 64-bit division per pivot and element (__aeabi_ldivmod
 * on a Cortex-M3); no 128-bit integer.  All shifts, half-LSBs, accumulator bounds and formats are computed at init by the
 * Python kernels (fixedpoint/kernels.py) and copied into one int64 buffer; this file only runs
 * them.  Build: gcc -O2 -std=c99 -ffp-contract=off (arithmetic >> on signed values, as gcc defines it);
 * cross: arm-none-eabi-gcc -mcpu=cortex-m3 -mthumb -mfloat-abi=soft.  Doubles only at the shell interface:
 * the quantizer of y, v, u and the telemetry views.
 * cfx_step allocates nothing.
 */
#include <math.h>
#include <stdint.h>
#include <string.h>

#include "channel_fx.h"

int64_t cfx_sizeof(void) { return (int64_t)sizeof(cfx_state); }

/* numpy's int64 shifts: a shift by >= 64 gives 0 (left) or the sign (right) */
static inline int64_t shl64(int64_t a, int64_t s) { return s >= 64 ? 0 : (int64_t)((uint64_t)a << s); }
static inline int64_t shr64(int64_t a, int64_t s) { return s >= 64 ? (a < 0 ? -1 : 0) : (a >> s); }

/* RoundSaturate: acc -> out (round, shift, saturate; optional pre-clip and left shift) */
static void fin(const cfx_state *st, const int64_t *acc, int64_t *out, int len, const int64_t *K, int any_l,
                int64_t *cnt)
{
    const int64_t *r = K, *l = K + len, *hf = K + 2 * len, *plo = K + 3 * len, *phi = K + 4 * len;
    for (int i = 0; i < len; i++) {
        int64_t a = acc[i];
        if (any_l) {
            if (a > phi[i]) { *cnt += 1; a = phi[i]; }
            else if (a < plo[i]) { *cnt += 1; a = plo[i]; }
            a = shl64(a, l[i]);
        }
        a = shr64(a + hf[i], r[i]);
        if (a > st->hi_w) { *cnt += 1; a = st->hi_w; }
        else if (a < st->lo_w) { *cnt += 1; a = st->lo_w; }
        out[i] = a;
    }
}

/* MatVec: out = sat(round(A x)), A m x n; K = [sh (m n), half (m n), final (5 m)]; out may alias x */
static void matvec(const cfx_state *st, int k, const int64_t *a, const int64_t *x, int64_t *out, int m, int n,
                   int sig)
{
    const int64_t *K = st->B + st->koff[k];
    const int64_t *sh = K, *hf = K + m * n;
    int64_t *acc = st->B + st->off[CFX_ACC];
    for (int i = 0; i < m; i++) {
        int64_t s = 0;
        for (int j = 0; j < n; j++) {
            int64_t p = a[i * n + j] * x[j];
            s += shr64(p + hf[i * n + j], sh[i * n + j]);
        }
        acc[i] = s;
    }
    fin(st, acc, out, m, K + 2 * m * n, (int)st->kanyl[k], st->ovf + sig);
}

/* Terms over a rows x cols shape, 1 or 2 terms a_t[i ra + j ca] * b_t[i rb + j cb];
 * K = [sh0, half0, (sh1, half1), final (5 len)] */
typedef struct { const int64_t *a, *b; int ra, ca, rb, cb; } term;

static void terms(const cfx_state *st, int k, int rows, int cols, int nt, const term *t, int64_t *out, int sig)
{
    const int len = rows * cols;
    const int64_t *K = st->B + st->koff[k];
    int64_t *acc = st->B + st->off[CFX_ACC];
    for (int i = 0; i < rows; i++)
        for (int j = 0; j < cols; j++) {
            int e = i * cols + j;
            int64_t s = 0;
            for (int q = 0; q < nt; q++) {
                const int64_t *sh = K + 2 * q * len, *hf = sh + len;
                int64_t p = t[q].a[i * t[q].ra + j * t[q].ca] * t[q].b[i * t[q].rb + j * t[q].cb];
                s += shr64(p + hf[e], sh[e]);
            }
            acc[e] = s;
        }
    fin(st, acc, out, len, K + 2 * nt * len, (int)st->kanyl[k], st->ovf + sig);
}

/* Quantizer nearest/saturate: double -> raw (fixedpoint.Quantizer with rounding 'nearest') */
static int64_t quantize(cfx_state *st, int q, double x, int sig)
{
    double y;
    int f = (int)st->q_frac[q];
    if (f > 0) {
        y = x < -st->q_xbig[q] ? -st->q_xbig[q] : x;
        y = y > st->q_xbig[q] ? st->q_xbig[q] : y;
        y = ldexp(y, f);
    } else {
        y = ldexp(x, f);
    }
    y = y < -st->q_big ? -st->q_big : y;
    y = y > st->q_big ? st->q_big : y;
    double fl = floor(y);
    y = fl + ((y - fl) >= 0.5 ? 1.0 : 0.0);
    if (isnan(y)) { st->ovf[sig] += 1; y = 0.0; }
    int over = y > st->q_hi_f[q], under = y < st->q_lo_f[q];
    st->ovf[sig] += over + under;
    if (y < st->q_lo_f[q]) y = st->q_lo_f[q];
    if (y > st->q_hi_f[q]) y = st->q_hi_f[q];
    int64_t r = (int64_t)y;
    if (!st->q_hi_exact[q] && over) r = st->q_hi[q];
    return r;
}

/* int64 helpers of the implicit solve (fixed.py's _c64, _r64, _div): each is the exact value clamped to
 * int64, a clamp counted under the quantity's signal and in ovf64 (never a wrap).  Only int64 adds,
 * compares and shifts: what a Cortex-M3 does with ADDS/ADC and two-word shifts. */
static inline int64_t clamp_ev(cfx_state *st, int sig, int up)
{
    st->ovf[sig] += 1;
    st->ovf64 += 1;
    return up ? INT64_MAX : INT64_MIN;
}
static inline int64_t add64(cfx_state *st, int64_t a, int64_t b, int sig)
{
    if (b > 0 && a > INT64_MAX - b) return clamp_ev(st, sig, 1);
    if (b < 0 && a < INT64_MIN - b) return clamp_ev(st, sig, 0);
    return a + b;
}
static inline int64_t sub64(cfx_state *st, int64_t a, int64_t b, int sig)
{
    if (b < 0 && a > INT64_MAX + b) return clamp_ev(st, sig, 1);
    if (b > 0 && a < INT64_MIN + b) return clamp_ev(st, sig, 0);
    return a - b;
}
/* a * 2^-s: nearest (ties toward +inf) for s > 0, as (a >> s) + bit s-1 of a (no a + half that could leave
 * int64); an exact left shift for s <= 0, saturated at the int64 rails */
static inline int64_t r64(cfx_state *st, int64_t a, int64_t s, int sig)
{
    if (s > 0) {
        if (s >= 64) return 0;                     /* |a| <= 2^63 <= 2^(s-1): rounds to 0 */
        return (a >> s) + ((a >> (s - 1)) & 1);
    }
    s = -s;
    if (a == 0 || s == 0) return a;
    if (s >= 64) return clamp_ev(st, sig, a > 0);
    if (a > (INT64_MAX >> s)) return clamp_ev(st, sig, 1);
    if (a < (INT64_MIN >> s)) return clamp_ev(st, sig, 0);
    return (int64_t)((uint64_t)a << s);
}
static inline int64_t sat(cfx_state *st, int64_t v, int sig)
{
    if (v > st->hi_w) { st->ovf[sig] += 1; return st->hi_w; }
    if (v < st->lo_w) { st->ovf[sig] += 1; return st->lo_w; }
    return v;
}
/* round(num / d), d > 0 (fits 32 bits): floor((2 num + d) / (2 d)), numerator saturated in int64 */
static inline int64_t div64(cfx_state *st, int64_t num, int64_t d, int sig)
{
    int64_t a = add64(st, add64(st, num, num, sig), d, sig), d2 = d + d;
    int64_t q = a / d2;
    if (a % d2 != 0 && a < 0) q -= 1;
    return q;
}

#define G CFX_GUARD
static void implicit_step(cfx_state *st)
{
    const int n = st->npar;
    int64_t *B = st->B;
    const int64_t *ta = B + st->off[CFX_TC_AUG];            /* n x (n + 1) */
    const int64_t *fM = B + st->off[CFX_FM], *fE = B + st->off[CFX_FE], *fL = B + st->off[CFX_FL];
    const int64_t *fD = B + st->off[CFX_FD], *fT = B + st->off[CFX_FT], *fC = B + st->off[CFX_FC];
    const int64_t *fth = B + st->off[CFX_FTH], *fb = B + st->off[CFX_FB], *fz = B + st->off[CFX_FZ];
    const int64_t *fyd = B + st->off[CFX_FYD];
    int64_t *M = B + st->off[CFX_MI], *E = B + st->off[CFX_EI], *L = B + st->off[CFX_LI];
    int64_t *D = B + st->off[CFX_DI], *x = B + st->off[CFX_XI], *th = B + st->off[CFX_THETA];
    const int64_t hl = st->hl_raw, fhl = st->hl_frac;     /* a word: hl * (a word) is exact in int64 */
    const int np1 = n + 1;
    enum { kM = CFX_SIG_M, kD = CFX_SIG_D, kE = CFX_SIG_E, kL = CFX_SIG_L, kb = CFX_SIG_B, kz = CFX_SIG_Z,
           kyd = CFX_SIG_YD, kth = CFX_SIG_THETA };
    /* M = I - hl T */
    for (int i = 0; i < n; i++)
        for (int j = 0; j <= i; j++) {
            int64_t fo = fM[i * n + j];
            int64_t acc = r64(st, -hl * ta[i * np1 + j], fhl + fT[i * n + j] - fo - G, kM);
            if (i == j) acc = add64(st, acc, r64(st, 1, -(fo + G), kM), kM);
            M[i * n + j] = sat(st, r64(st, acc, G, kM), kM);
        }
    /* LDL' */
    for (int j = 0; j < n; j++) {
        int64_t fo = fD[j];
        int64_t acc = r64(st, M[j * n + j], fM[j * n + j] - fo - G, kD);
        for (int k = 0; k < j; k++)
            acc = sub64(st, acc, r64(st, L[j * n + k] * E[j * n + k], fL[j * n + k] + fE[j * n + k] - fo - G, kD), kD);
        int64_t dj = sat(st, r64(st, acc, G, kD), kD);
        if (dj <= 0) { st->ovf[kD] += 1; dj = 1; }
        D[j] = dj;
        for (int i = j + 1; i < n; i++) {
            fo = fE[i * n + j];
            int64_t a2 = r64(st, M[i * n + j], fM[i * n + j] - fo - G, kE);
            for (int k = 0; k < j; k++)
                a2 = sub64(st, a2, r64(st, L[i * n + k] * E[j * n + k], fL[i * n + k] + fE[j * n + k] - fo - G, kE),
                           kE);
            int64_t eij = sat(st, r64(st, a2, G, kE), kE);
            E[i * n + j] = eij;
            int64_t num = r64(st, eij, fE[i * n + j] - fD[j] - fL[i * n + j], kL);
            L[i * n + j] = sat(st, div64(st, num, dj, kL), kL);
        }
    }
    for (int sub = 0; sub < st->substeps; sub++) {
        /* b = theta + hl C ; forward L z = b */
        for (int i = 0; i < n; i++) {
            int64_t fo = fz[i];
            int64_t bi = add64(st, r64(st, th[i], fth[i] - fb[i] - G, kb),
                               r64(st, hl * ta[i * np1 + n], fhl + fC[i] - fb[i] - G, kb), kb);
            int64_t bs = sat(st, r64(st, bi, G, kb), kb);
            int64_t acc = r64(st, bs, fb[i] - fo - G, kz);
            for (int k = 0; k < i; k++)
                acc = sub64(st, acc, r64(st, L[i * n + k] * x[k], fL[i * n + k] + fz[k] - fo - G, kz), kz);
            x[i] = sat(st, r64(st, acc, G, kz), kz);
        }
        /* yd = z / D */
        for (int i = 0; i < n; i++) {
            int64_t num = r64(st, x[i], fz[i] - fD[i] - fyd[i], kyd);
            x[i] = sat(st, div64(st, num, D[i], kyd), kyd);
        }
        /* backward L' theta = yd */
        for (int i = n - 1; i >= 0; i--) {
            int64_t fo = fth[i];
            int64_t acc = r64(st, x[i], fyd[i] - fo - G, kth);
            for (int k = i + 1; k < n; k++)
                acc = sub64(st, acc, r64(st, L[k * n + i] * x[k], fL[k * n + i] + fth[k] - fo - G, kth), kth);
            x[i] = sat(st, r64(st, acc, G, kth), kth);
        }
        for (int i = 0; i < n; i++)
            th[i] = x[i];
    }
}

static int64_t control(cfx_state *st)
{
    int64_t *B = st->B;
    int64_t *ur = B + st->off[CFX_UR];
    matvec(st, CFX_K_CTL, B + st->off[CFX_THETA], B + st->off[CFX_ZC], ur, 1, st->npar, CFX_SIG_U_RAW);
    return ur[0];
}

/* One pair of filters, in place (kernel, matrix region, state, overflow signal for each): the y filter's
 * state zy[0..len) extended by the previous and the current output, the u filter's zu[0..len) by the
 * previous control. */
static void filter_pair(cfx_state *st, int k_y, int a_y, int64_t *zy, int sig_y, int k_u, int a_u, int64_t *zu,
                        int sig_u, int len, int64_t y_prev, int64_t y, int64_t u_prev)
{
    int64_t *B = st->B;
    zy[len] = y_prev;
    zy[len + 1] = y;
    matvec(st, k_y, B + st->off[a_y], zy, zy, len, len + 2, sig_y);
    zu[len] = u_prev;
    matvec(st, k_u, B + st->off[a_u], zu, zu, len, len + 1, sig_u);
}

void cfx_reset(cfx_state *st)
{
    int64_t *B = st->B;
    memset(B + st->off[CFX_STATE0], 0, sizeof(int64_t) * (size_t)(st->off[CFX_STATE1] - st->off[CFX_STATE0]));
    memcpy(B + st->off[CFX_THETA], B + st->off[CFX_THETA0], sizeof(int64_t) * (size_t)st->npar);
    for (int i = 0; i < st->npar; i++)
        st->theta[i] = (double)B[st->off[CFX_THETA] + i] * st->theta_scale[i];
    st->tick = 0;
    st->first = 1;
    st->u = (st->u_min <= 0.0 && 0.0 <= st->u_max) ? 0.0 : st->u_min;
    st->u_raw = st->u;
    st->x = 0.0;
    st->y_model = 0.0;
    st->track_err = 0.0;
    st->sat = 0;
    st->faults = 0;
    st->input_rejects = st->output_rejects = st->gp_bound_hits = st->sat_freezes = st->adapt_ticks = 0;
    st->ovf_total = 0;
    st->ovf64 = 0;
}

double cfx_step(cfx_state *st, double y, double v, int adapt)
{
    if (!(isfinite(y) && isfinite(v))) {
        st->faults |= DAC_FAULT_INPUT;
        st->input_rejects += 1;
        return st->u;
    }
    int64_t *B = st->B;
    const int n = st->n, nf = st->nf, np_ = st->npar, nm = st->nm;
    int64_t yr = quantize(st, 0, y, CFX_SIG_Y);
    int64_t vr = quantize(st, 1, v, CFX_SIG_V);
    int64_t upr = quantize(st, 2, st->u, CFX_SIG_U);
    int64_t *yprev = B + st->off[CFX_YPREV], *vprev = B + st->off[CFX_VPREV];
    if (st->first) yprev[0] = yr;
    int64_t ypr = yprev[0];
    int64_t *zy = B + st->off[CFX_ZY], *zu = B + st->off[CFX_ZU], *zqy = B + st->off[CFX_ZQY];
    int64_t *zqu = B + st->off[CFX_ZQU], *zm = B + st->off[CFX_ZM], *phi = B + st->off[CFX_PHI];
    int64_t *xr = B + st->off[CFX_XR], *gphi = B + st->off[CFX_GPHI], *gx = B + st->off[CFX_GX];
    int64_t *tm = B + st->off[CFX_TMAT], *cv = B + st->off[CFX_CVEC], *ta = B + st->off[CFX_TC_AUG];
    int64_t *zc = B + st->off[CFX_ZC], *th = B + st->off[CFX_THETA], *thp = B + st->off[CFX_THETA_PREV];
    const int64_t *cst = B + st->off[CFX_CONSTS];  /* decay, gain, ngain, pstar0 */
    /* 1. regressor filters 1/(p* q), eq. 4-2 */
    filter_pair(st, CFX_K_Y, CFX_AY, zy, CFX_SIG_W_Y, CFX_K_U, CFX_AU, zu, CFX_SIG_W_U, nf, ypr, yr, upr);
    /* 2. regressor and target, eq. 3-12 */
    for (int i = 0; i < n; i++) {
        phi[i] = zy[nf - n + i];
        phi[n + i] = zu[nf - n + i];
    }
    phi[2 * n] = yr;
    matvec(st, CFX_K_X, B + st->off[CFX_QC], zu + (nf - n - 1), xr, 1, n + 1, CFX_SIG_X);
    /* 3. weight filter, eq. 3-11 */
    {
        term t1[1] = {{cst + 2, phi, 0, 0, 0, 1}};
        terms(st, CFX_K_GPHI, 1, np_, 1, t1, gphi, CFX_SIG_GPHI);
        term t2[1] = {{cst + 1, xr, 0, 0, 0, 0}};
        terms(st, CFX_K_GX, 1, 1, 1, t2, gx, CFX_SIG_GX);
        term t3[2] = {{cst + 0, tm, 0, 0, np_, 1}, {gphi, phi, 1, 0, 0, 1}};
        terms(st, CFX_K_T, np_, np_, 2, t3, tm, CFX_SIG_T);
        term t4[2] = {{cst + 0, cv, 0, 0, 0, 1}, {gx, phi, 0, 0, 0, 1}};
        terms(st, CFX_K_C, 1, np_, 2, t4, cv, CFX_SIG_C);
    }
    if (st->tick % st->tc_hold == 0)
        for (int i = 0; i < np_; i++) {
            for (int j = 0; j < np_; j++)
                ta[i * (np_ + 1) + j] = tm[i * np_ + j];
            ta[i * (np_ + 1) + np_] = cv[i];
        }
    /* 5a. control-law filters 1/q, eq. 4-3 */
    filter_pair(st, CFX_K_QY, CFX_AQY, zqy, CFX_SIG_XQ_Y, CFX_K_QU, CFX_AQU, zqu, CFX_SIG_XQ_U, n, ypr, yr, upr);
    for (int i = 0; i < n; i++) {
        zc[i] = zqy[i];
        zc[n + i] = zqu[i];
    }
    {
        term t5[1] = {{cst + 3, &vr, 0, 0, 0, 0}};
        terms(st, CFX_K_PV, 1, 1, 1, t5, zc + 2 * n, CFX_SIG_PV);
    }
    /* 4. estimator */
    if (adapt) {
        const int sat_ = st->sat;
        const int frozen = st->sat_freeze && sat_ != 0;
        int64_t u_old = 0;
        if (frozen) {
            memcpy(thp, th, sizeof(int64_t) * (size_t)np_);
            u_old = control(st);
        }
        implicit_step(st);
        if (st->gp_bound_on) {
            int64_t g = th[np_ - 1];
            if (st->gp_sign * g < st->gp_min) {
                th[np_ - 1] = st->gp_sign * st->gp_min;
                st->gp_bound_hits += 1;
            }
        }
        if (frozen) {
            int64_t u_new = control(st);
            if ((sat_ > 0 && u_new > u_old) || (sat_ < 0 && u_new < u_old)) {
                memcpy(th, thp, sizeof(int64_t) * (size_t)np_);
                st->sat_freezes += 1;
            } else {
                st->adapt_ticks += 1;
            }
        } else {
            st->adapt_ticks += 1;
        }
    }
    /* 5b. control law, integer actuator limits */
    int64_t ur = control(st), u_int;
    if (ur > st->u_hi) { u_int = st->u_hi; st->sat = 1; }
    else if (ur < st->u_lo) { u_int = st->u_lo; st->sat = -1; }
    else { u_int = ur; st->sat = 0; }
    /* 6. reference model, ZOH in v */
    zm[nm] = vprev[0];
    matvec(st, CFX_K_M, B + st->off[CFX_AM], zm, zm, nm, nm + 1, CFX_SIG_M_);
    {
        int64_t *ymr = B + st->off[CFX_YMR];
        term t6[1] = {{cst + 3, zm + (nm - 1), 0, 0, 0, 0}};
        terms(st, CFX_K_YM, 1, 1, 1, t6, ymr, CFX_SIG_Y_MODEL);
        st->y_model = (double)ymr[0] * st->ym_scale;
    }
    st->track_err = y - st->y_model;
    st->x = (double)xr[0] * st->x_scale;
    st->u_raw = (double)ur * st->u_scale;
    double u = (double)u_int * st->u_scale;
    if (u > st->u_max) u = st->u_max;
    else if (u < st->u_min) u = st->u_min;
    st->u = u;
    for (int i = 0; i < np_; i++)
        st->theta[i] = (double)th[i] * st->theta_scale[i];
    yprev[0] = yr;
    vprev[0] = vr;
    st->first = 0;
    st->tick += 1;
    int64_t tot = 0;
    for (int i = 0; i < CFX_NSIG; i++)
        tot += st->ovf[i];
    st->ovf_total = tot;
    return u;
}
