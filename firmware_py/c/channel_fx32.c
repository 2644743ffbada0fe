/* c-fxW target (c-fx32): the fixed-point DAC channel of firmware_py/targets/fixed.py in C, bit-exact.
 *
 * Same algorithm and integer arithmetic as fixed.py with fixedpoint/kernels.py (per-element Q formats, W-bit
 * words): exact int64 products, nearest rounding (ties toward +inf: add half an LSB, arithmetic shift right),
 * saturation at the output word, never a wrap, every saturated element counted under its signal's name; the
 * implicit Hopfield step's LDL' solve in int64 with every left shift, sum and division numerator saturated at
 * the int64 rails (counted: ovf64), as fixed.py.  Integer-only: int64 products of 32-bit words (SMULL/SMLAL),
 * 64-bit adds, shifts and one 64-bit division per pivot and element (__aeabi_ldivmod on a Cortex-M3); no
 * 128-bit integer.  All shifts, half-LSBs, accumulator bounds and formats are computed at init by the Python
 * kernels (fixedpoint/kernels.py) and copied into three buffers: W (int32_t: the signals, their coefficients and
 * formats, the LDL' factors: every value a 32-bit word), B (int64_t: the accumulator scratch) and K (const
 * int64_t: the kernel plans, whose half-LSBs and clamp bounds need 64 bits; constants, so a board keeps them in
 * flash); this file only runs them.
 * Build: gcc -O2 -std=c99 -ffp-contract=off (arithmetic >> on signed values, as gcc defines it); cross:
 * arm-none-eabi-gcc -mcpu=cortex-m3 -mthumb -mfloat-abi=soft.  Integer only, its interface too: cfx_step_q takes
 * y, v as words of the caller's fractions (fw_fx.h), rescales them into the channel's input formats (nearest,
 * saturated and counted), returns u as a word of the caller's fraction; the telemetry (u_q, u_raw_q,
 * y_model_q, track_err_q, theta in W) are words whose fractions the state holds (f_u, f_ym, W's FTH region).
 * The host's float views are computed in Python (targets/c_channel.py).  cfx_step_q allocates nothing.
 */
#include <stdint.h>
#include <string.h>

#include "channel_fx.h"
#include "fw_fx.h"

int64_t cfx_sizeof(void) { return (int64_t)sizeof(cfx_state); }

/* numpy's int64 shifts: a shift by >= 64 gives 0 (left) or the sign (right) */
static inline int64_t shl64(int64_t a, int64_t s) { return s >= 64 ? 0 : (int64_t)((uint64_t)a << s); }
static inline int64_t shr64(int64_t a, int64_t s) { return s >= 64 ? (a < 0 ? -1 : 0) : (a >> s); }

/* RoundSaturate: acc -> out (round, shift, saturate; optional pre-clip and left shift) */
static void fin(const cfx_state *st, const int64_t *acc, int32_t *out, int len, const int64_t *K, int any_l,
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
        out[i] = (int32_t)a;                        /* inside the 32-bit word here */
    }
}

/* MatVec: out = sat(round(A x)), A m x n; K = [sh (m n), half (m n), final (5 m)]; out may alias x */
static void matvec(const cfx_state *st, int k, const int32_t *a, const int32_t *x, int32_t *out, int m, int n,
                   int sig)
{
    const int64_t *K = st->K + st->koff[k];
    const int64_t *sh = K, *hf = K + m * n;
    int64_t *acc = st->B;                      /* B starts with the accumulator scratch */
    for (int i = 0; i < m; i++) {
        int64_t s = 0;
        for (int j = 0; j < n; j++) {
            int64_t p = (int64_t)a[i * n + j] * x[j];     /* SMULL */
            s += shr64(p + hf[i * n + j], sh[i * n + j]);
        }
        acc[i] = s;
    }
    fin(st, acc, out, m, K + 2 * m * n, (int)st->kanyl[k], st->ovf + sig);
}

/* Terms over a rows x cols shape, 1 or 2 terms a_t[i ra + j ca] * b_t[i rb + j cb];
 * K = [sh0, half0, (sh1, half1), final (5 len)] */
typedef struct { const int32_t *a, *b; int ra, ca, rb, cb; } term;

static void terms(const cfx_state *st, int k, int rows, int cols, int nt, const term *t, int32_t *out, int sig)
{
    const int len = rows * cols;
    const int64_t *K = st->K + st->koff[k];
    int64_t *acc = st->B;                      /* B starts with the accumulator scratch */
    for (int i = 0; i < rows; i++)
        for (int j = 0; j < cols; j++) {
            int e = i * cols + j;
            int64_t s = 0;
            for (int q = 0; q < nt; q++) {
                const int64_t *sh = K + 2 * q * len, *hf = sh + len;
                int64_t p = (int64_t)t[q].a[i * t[q].ra + j * t[q].ca] * t[q].b[i * t[q].rb + j * t[q].cb];
                s += shr64(p + hf[e], sh[e]);
            }
            acc[e] = s;
        }
    fin(st, acc, out, len, K + 2 * nt * len, (int)st->kanyl[k], st->ovf + sig);
}

/* The word interface's quantizer: word q of fraction f_from into the channel's input format f_to, rounded to
 * nearest (ties toward +inf) or shifted left, saturated at the channel's word and counted (fixed.py's
 * _rescale_in: the exact value clamped) */
static int32_t rescale_in(cfx_state *st, int32_t q, int f_from, int f_to, int sig)
{
    const int d = f_to - f_from;
    int64_t v;
    if (d >= 0) {
        if (q == 0) return 0;
        v = d >= 32 ? (q > 0 ? INT64_MAX : INT64_MIN) : (int64_t)q * ((int64_t)1 << d);
    } else {
        v = fx_rshr(q, -d);
    }
    if (v > st->hi_w) { st->ovf[sig] += 1; return (int32_t)st->hi_w; }
    if (v < st->lo_w) { st->ovf[sig] += 1; return (int32_t)st->lo_w; }
    return (int32_t)v;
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
    int32_t *W = st->W;
    const int32_t *ta = W + st->off[CFX_TC_AUG];            /* n x (n + 1) */
    const int32_t *fM = W + st->off[CFX_FM], *fE = W + st->off[CFX_FE], *fL = W + st->off[CFX_FL];
    const int32_t *fD = W + st->off[CFX_FD], *fT = W + st->off[CFX_FT], *fC = W + st->off[CFX_FC];
    const int32_t *fth = W + st->off[CFX_FTH], *fb = W + st->off[CFX_FB], *fz = W + st->off[CFX_FZ];
    const int32_t *fyd = W + st->off[CFX_FYD];
    int32_t *M = W + st->off[CFX_MI], *E = W + st->off[CFX_EI], *L = W + st->off[CFX_LI];
    int32_t *D = W + st->off[CFX_DI], *x = W + st->off[CFX_XI], *th = W + st->off[CFX_THETA];
    const int64_t hl = st->hl_raw, fhl = st->hl_frac;     /* a word: hl * (a word) is exact in int64 */
    const int np1 = n + 1;
    enum { kM = CFX_SIG_M, kD = CFX_SIG_D, kE = CFX_SIG_E, kL = CFX_SIG_L, kb = CFX_SIG_B, kz = CFX_SIG_Z,
           kyd = CFX_SIG_YD, kth = CFX_SIG_THETA };
    /* M = I - hl T */
    for (int i = 0; i < n; i++)
        for (int j = 0; j <= i; j++) {
            int64_t fo = fM[i * n + j];
            int64_t acc = r64(st, -hl * (int64_t)ta[i * np1 + j], fhl + fT[i * n + j] - fo - G, kM);
            if (i == j) acc = add64(st, acc, r64(st, 1, -(fo + G), kM), kM);
            M[i * n + j] = (int32_t)sat(st, r64(st, acc, G, kM), kM);
        }
    /* LDL' */
    for (int j = 0; j < n; j++) {
        int64_t fo = fD[j];
        int64_t acc = r64(st, M[j * n + j], fM[j * n + j] - fo - G, kD);
        for (int k = 0; k < j; k++)
            acc = sub64(st, acc,
                        r64(st, (int64_t)L[j * n + k] * E[j * n + k], fL[j * n + k] + fE[j * n + k] - fo - G, kD), kD);
        int64_t dj = sat(st, r64(st, acc, G, kD), kD);
        if (dj <= 0) { st->ovf[kD] += 1; dj = 1; }
        D[j] = (int32_t)dj;
        for (int i = j + 1; i < n; i++) {
            fo = fE[i * n + j];
            int64_t a2 = r64(st, M[i * n + j], fM[i * n + j] - fo - G, kE);
            for (int k = 0; k < j; k++)
                a2 = sub64(st, a2,
                           r64(st, (int64_t)L[i * n + k] * E[j * n + k], fL[i * n + k] + fE[j * n + k] - fo - G, kE), kE);
            int64_t eij = sat(st, r64(st, a2, G, kE), kE);
            E[i * n + j] = (int32_t)eij;
            int64_t num = r64(st, eij, fE[i * n + j] - fD[j] - fL[i * n + j], kL);
            L[i * n + j] = (int32_t)sat(st, div64(st, num, dj, kL), kL);
        }
    }
    for (int sub = 0; sub < st->substeps; sub++) {
        /* b = theta + hl C ; forward L z = b */
        for (int i = 0; i < n; i++) {
            int64_t fo = fz[i];
            int64_t bi = add64(st, r64(st, th[i], fth[i] - fb[i] - G, kb),
                               r64(st, hl * (int64_t)ta[i * np1 + n], fhl + fC[i] - fb[i] - G, kb), kb);
            int64_t bs = sat(st, r64(st, bi, G, kb), kb);
            int64_t acc = r64(st, bs, fb[i] - fo - G, kz);
            for (int k = 0; k < i; k++)
                acc = sub64(st, acc, r64(st, (int64_t)L[i * n + k] * x[k], fL[i * n + k] + fz[k] - fo - G, kz), kz);
            x[i] = (int32_t)sat(st, r64(st, acc, G, kz), kz);
        }
        /* yd = z / D */
        for (int i = 0; i < n; i++) {
            int64_t num = r64(st, x[i], fz[i] - fD[i] - fyd[i], kyd);
            x[i] = (int32_t)sat(st, div64(st, num, D[i], kyd), kyd);
        }
        /* backward L' theta = yd */
        for (int i = n - 1; i >= 0; i--) {
            int64_t fo = fth[i];
            int64_t acc = r64(st, x[i], fyd[i] - fo - G, kth);
            for (int k = i + 1; k < n; k++)
                acc = sub64(st, acc, r64(st, (int64_t)L[k * n + i] * x[k], fL[k * n + i] + fth[k] - fo - G, kth), kth);
            x[i] = (int32_t)sat(st, r64(st, acc, G, kth), kth);
        }
        for (int i = 0; i < n; i++)
            th[i] = x[i];
    }
}

static int64_t control(cfx_state *st)
{
    int32_t *W = st->W;
    int32_t *ur = W + st->off[CFX_UR];
    matvec(st, CFX_K_CTL, W + st->off[CFX_THETA], W + st->off[CFX_ZC], ur, 1, st->npar, CFX_SIG_U_RAW);
    return ur[0];
}

/* One pair of filters, in place (kernel, matrix region, state, overflow signal for each): the y filter's
 * state zy[0..len) extended by the previous and the current output, the u filter's zu[0..len) by the
 * previous control. */
static void filter_pair(cfx_state *st, int k_y, int a_y, int32_t *zy, int sig_y, int k_u, int a_u, int32_t *zu,
                        int sig_u, int len, int32_t y_prev, int32_t y, int32_t u_prev)
{
    int32_t *W = st->W;
    zy[len] = y_prev;
    zy[len + 1] = y;
    matvec(st, k_y, W + st->off[a_y], zy, zy, len, len + 2, sig_y);
    zu[len] = u_prev;
    matvec(st, k_u, W + st->off[a_u], zu, zu, len, len + 1, sig_u);
}

void cfx_reset(cfx_state *st)
{
    int32_t *W = st->W;
    memset(W + st->off[CFX_STATE0], 0, sizeof(int32_t) * (size_t)(st->off[CFX_STATE1] - st->off[CFX_STATE0]));
    memcpy(W + st->off[CFX_THETA], W + st->off[CFX_THETA0], sizeof(int32_t) * (size_t)st->npar);
    for (int i = 0; i < CFX_NSIG; i++)
        st->ovf[i] = 0;
    st->tick = 0;
    st->first = 1;
    st->u_q = st->u0_q;                             /* 0 when the actuator range holds it, else u_min */
    st->u_raw_q = st->u0_q;
    st->y_model_q = 0;
    st->track_err_q = 0;
    st->sat = 0;
    st->faults = 0;
    st->input_rejects = st->output_rejects = st->gp_bound_hits = st->sat_freezes = st->adapt_ticks = 0;
    st->ovf_total = 0;
    st->ovf64 = 0;
}

void cfx_set_u_q(cfx_state *st, int32_t u, int f_u)
{
    const int32_t q = rescale_in(st, u, f_u, st->f_u, CFX_SIG_U);
    st->u_q = q;
    st->u_raw_q = q;
    st->sat = 0;
}

/* the integer tick from the quantized inputs on (fixed.py's _core); *ur_out: u_raw, returns u after the integer
 * actuator limits */
static int64_t core(cfx_state *st, int32_t yr, int32_t vr, int32_t upr, int adapt, int64_t *ur_out)
{
    int32_t *W = st->W;
    const int n = st->n, nf = st->nf, np_ = st->npar, nm = st->nm;
    int32_t *yprev = W + st->off[CFX_YPREV], *vprev = W + st->off[CFX_VPREV];
    if (st->first) yprev[0] = yr;
    int32_t ypr = yprev[0];
    int32_t *zy = W + st->off[CFX_ZY], *zu = W + st->off[CFX_ZU], *zqy = W + st->off[CFX_ZQY];
    int32_t *zqu = W + st->off[CFX_ZQU], *zm = W + st->off[CFX_ZM], *phi = W + st->off[CFX_PHI];
    int32_t *xr = W + st->off[CFX_XR], *gphi = W + st->off[CFX_GPHI], *gx = W + st->off[CFX_GX];
    int32_t *tm = W + st->off[CFX_TMAT], *cv = W + st->off[CFX_CVEC], *ta = W + st->off[CFX_TC_AUG];
    int32_t *zc = W + st->off[CFX_ZC], *th = W + st->off[CFX_THETA], *thp = W + st->off[CFX_THETA_PREV];
    const int32_t *cst = W + st->off[CFX_CONSTS];  /* decay, gain, ngain, pstar0 */
    /* 1. regressor filters 1/(p* q), eq. 4-2 */
    filter_pair(st, CFX_K_Y, CFX_AY, zy, CFX_SIG_W_Y, CFX_K_U, CFX_AU, zu, CFX_SIG_W_U, nf, ypr, yr, upr);
    /* 2. regressor and target, eq. 3-12 */
    for (int i = 0; i < n; i++) {
        phi[i] = zy[nf - n + i];
        phi[n + i] = zu[nf - n + i];
    }
    phi[2 * n] = yr;
    matvec(st, CFX_K_X, W + st->off[CFX_QC], zu + (nf - n - 1), xr, 1, n + 1, CFX_SIG_X);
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
            memcpy(thp, th, sizeof(int32_t) * (size_t)np_);
            u_old = control(st);
        }
        implicit_step(st);
        if (st->gp_bound_on) {
            int64_t g = th[np_ - 1];
            if (st->gp_sign * g < st->gp_min) {
                th[np_ - 1] = (int32_t)(st->gp_sign * st->gp_min);
                st->gp_bound_hits += 1;
            }
        }
        if (frozen) {
            int64_t u_new = control(st);
            if ((sat_ > 0 && u_new > u_old) || (sat_ < 0 && u_new < u_old)) {
                memcpy(th, thp, sizeof(int32_t) * (size_t)np_);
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
    matvec(st, CFX_K_M, W + st->off[CFX_AM], zm, zm, nm, nm + 1, CFX_SIG_M_);
    {
        term t6[1] = {{cst + 3, zm + (nm - 1), 0, 0, 0, 0}};
        terms(st, CFX_K_YM, 1, 1, 1, t6, W + st->off[CFX_YMR], CFX_SIG_Y_MODEL);
    }
    *ur_out = ur;
    return u_int;
}

int32_t cfx_step_q(cfx_state *st, int32_t y, int f_y, int32_t v, int f_v, int adapt, int f_u)
{
    int32_t *W = st->W;
    if (y == FX_NAN || v == FX_NAN) {               /* a non-finite input: the previous u */
        st->faults |= DAC_FAULT_INPUT;
        st->input_rejects += 1;
        return fx_rescale(st->u_q, st->f_u, f_u);
    }
    const int32_t yr = rescale_in(st, y, f_y, st->f_y, CFX_SIG_Y);
    const int32_t vr = rescale_in(st, v, f_v, st->f_v, CFX_SIG_V);
    int64_t ur;
    const int64_t u_int = core(st, yr, vr, st->u_q, adapt, &ur);
    const int32_t ym = W[st->off[CFX_YMR]];
    st->y_model_q = ym;
    st->track_err_q = fx_sat((int64_t)fx_rescale(y, f_y, st->f_ym) - ym);   /* y - y_model, y_model's format */
    st->u_raw_q = (int32_t)ur;
    st->u_q = (int32_t)u_int;
    int64_t tot = 0;
    for (int i = 0; i < CFX_NSIG; i++)
        tot += st->ovf[i];
    st->ovf_total = tot;
    W[st->off[CFX_YPREV]] = yr;
    W[st->off[CFX_VPREV]] = vr;
    st->first = 0;
    st->tick += 1;
    return fx_rescale((int32_t)u_int, st->f_u, f_u);
}
