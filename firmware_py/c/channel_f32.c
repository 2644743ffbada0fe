/* c-f32 target: one DAC channel step in float32 (see channel_f32.h for the arithmetic contract).
 * Build: gcc -O2 -std=c99 -ffp-contract=off -fPIC -shared (IEEE binary32/binary64 on SSE, no FMA). */
#include <math.h>
#include <string.h>

#include "channel_f32.h"

int64_t cf32_sizeof(void) { return (int64_t)sizeof(cf32_state); }

/* Size of the float buffer (elements) for the state's dimensions; with base != NULL also points the
 * arrays into base (which must hold that many floats). */
int64_t cf32_layout(cf32_state *s, float *base)
{
    int64_t n = s->n, nf = s->nf, np_ = s->npar, nm = s->nm, npk = np_ * np_ + np_;
    int64_t off = 0;
#define TAKE(field, count) do { if (base) s->field = base + off; off += (count); } while (0)
    TAKE(f_phi, nf * nf); TAKE(f_gy_prev, nf); TAKE(f_gy_now, nf); TAKE(f_gu, nf);
    TAKE(q_phi, n * n); TAKE(q_gy_prev, n); TAKE(q_gy_now, n); TAKE(q_gu, n);
    TAKE(m_phi, nm * nm); TAKE(m_g, nm);
    TAKE(q_coef, n + 1); TAKE(theta0, np_);
    TAKE(w_y, nf); TAKE(w_u, nf); TAKE(xq_y, n); TAKE(xq_u, n); TAKE(m, nm); TAKE(phi, np_);
    TAKE(tc_hi, npk); TAKE(tc_lo, npk); TAKE(tc_inc, npk);
    TAKE(t_used, np_ * np_); TAKE(c_used, np_);
    TAKE(theta, np_); TAKE(uh, np_);
    TAKE(chol, np_ * np_); TAKE(tmp, np_ > nf ? np_ : nf); TAKE(ystage, np_);
    TAKE(theta_prev, np_); TAKE(u_est_prev, np_); TAKE(tmp_f, nf > nm ? (nf > n ? nf : n) : (nm > n ? nm : n));
#undef TAKE
    return off;
}

void cf32_reset(cf32_state *s)
{
    int np_ = s->npar, npk = np_ * np_ + np_;
    memset(s->w_y, 0, sizeof(float) * (size_t)s->nf);
    memset(s->w_u, 0, sizeof(float) * (size_t)s->nf);
    memset(s->xq_y, 0, sizeof(float) * (size_t)s->n);
    memset(s->xq_u, 0, sizeof(float) * (size_t)s->n);
    memset(s->m, 0, sizeof(float) * (size_t)s->nm);
    memset(s->phi, 0, sizeof(float) * (size_t)np_);
    memset(s->tc_hi, 0, sizeof(float) * (size_t)npk);
    memset(s->tc_lo, 0, sizeof(float) * (size_t)npk);
    memset(s->t_used, 0, sizeof(float) * (size_t)(np_ * np_));
    memset(s->c_used, 0, sizeof(float) * (size_t)np_);
    for (int i = 0; i < np_; i++) {           /* linear neuron: U = g^-1(theta0) = theta0 */
        s->theta[i] = s->theta0[i];
        s->uh[i] = s->theta0[i];
    }
    s->y_prev = 0.0;
    s->v_prev = 0.0;
    s->tick = 0;
    s->first = 1;
    s->u = (s->u_min <= 0.0 && 0.0 <= s->u_max) ? 0.0 : s->u_min;
    s->u_raw = s->u;
    s->x = 0.0;
    s->y_model = 0.0;
    s->track_err = 0.0;
    s->sat = 0;
    s->faults = 0;
    s->input_rejects = s->output_rejects = s->gp_bound_hits = s->sat_freezes = s->adapt_ticks = 0;
}

/* float dot product, left to right, one rounding per product and per sum (numpy's float32 result) */
static float dotf(const float *a, const float *b, int len)
{
    float acc = a[0] * b[0];
    for (int i = 1; i < len; i++)
        acc = acc + a[i] * b[i];
    return acc;
}

/* x <- Phi x + g_prev w_prev + g_now w_now (a zero input term is skipped, as in the Python code);
 * the inputs are doubles rounded to float first. */
static void filter(int len, const float *phi, const float *g_prev, const float *g_now, float *x, float *tmp,
                   double w_prev, double w_now)
{
    for (int i = 0; i < len; i++)
        tmp[i] = dotf(phi + (size_t)i * len, x, len);
    for (int i = 0; i < len; i++)
        x[i] = tmp[i];
    if (w_prev != 0.0) {
        float w = (float)w_prev;
        for (int i = 0; i < len; i++)
            x[i] = x[i] + g_prev[i] * w;
    }
    if (w_now != 0.0) {
        float w = (float)w_now;
        for (int i = 0; i < len; i++)
            x[i] = x[i] + g_now[i] * w;
    }
}

/* eq. 3-11 on double-word T and C: (hi, lo) <- decay (hi + lo) + increment, float only.  Dekker's
 * two-product for decay * hi (decay pre-split, hi split with 4097 = 2^12 + 1), Knuth's two-sum with the
 * increment, then renormalization; the same operation sequence as _weight_filter_dw. */
static void weight_filter_dw(cf32_state *s, float xf)
{
    const int np_ = s->npar, npk = np_ * np_ + np_;
    float *hi = s->tc_hi, *lo = s->tc_lo, *inc = s->tc_inc;
    const float *ph = s->phi;
    const float ng = -s->tc_gain, gx = s->tc_gain * xf;
    const float dh = s->decay_hi, dl = s->decay_lo, decay = s->tc_decay;
    for (int i = 0; i < np_; i++)
        for (int j = 0; j < np_; j++)
            inc[i * np_ + j] = (ph[i] * ph[j]) * ng;
    for (int i = 0; i < np_; i++)
        inc[np_ * np_ + i] = ph[i] * gx;
    for (int k = 0; k < npk; k++) {
        float h = hi[k], l = lo[k], d = inc[k];
        float a = h * 4097.0f;
        float b = a - h;
        a = a - b;
        b = h - a;
        float p = h * decay;
        float err = a * dh;
        err = err - p;
        err = err + a * dl;
        err = err + b * dh;
        err = err + b * dl;
        err = err + l * decay;
        float sm = p + d;
        float bb = sm - p;
        float t = sm - bb;
        p = p - t;
        bb = d - bb;
        p = p + bb;
        err = err + p;
        float nh = sm + err;
        hi[k] = nh;
        lo[k] = err - (nh - sm);
    }
}

/* u = h' xq_y + k' xq_u + g_p p*(0) v (eq. 4-3), the dot products in float, the sum in double */
static double control(const cf32_state *s, double v)
{
    const int n = s->n;
    const float *th = s->theta;
    return (double)dotf(th, s->xq_y, n) + (double)dotf(th + n, s->xq_u, n)
           + (double)th[s->npar - 1] * (double)s->pstar0 * v;
}

/* backward-Euler Hopfield step (I - h lam T) U+ = U + h lam C with T, C held; in-place Cholesky in
 * double with float storage, as hopfield._implicit does; linear neuron: theta = U */
static void implicit_step(cf32_state *s)
{
    const int n = s->npar;
    const double hl = (double)s->h * (double)s->lam;
    const float nhl = (float)(-hl), hlf = (float)hl;
    float *a = s->chol, *b = s->tmp, *u = s->uh;
    for (int k = 0; k < n * n; k++)
        a[k] = s->t_used[k] * nhl;
    for (int i = 0; i < n; i++)
        a[i * n + i] = a[i * n + i] + 1.0f;
    for (int j = 0; j < n; j++) {
        double d = (double)a[j * n + j];
        for (int kk = 0; kk < j; kk++) {
            double q = (double)a[j * n + kk];
            d -= q * q;
        }
        d = d > 0.0 ? sqrt(d) : 1e-300;
        a[j * n + j] = (float)d;
        for (int i = j + 1; i < n; i++) {
            double sum = (double)a[i * n + j];
            for (int kk = 0; kk < j; kk++)
                sum -= (double)a[i * n + kk] * (double)a[j * n + kk];
            a[i * n + j] = (float)(sum / d);
        }
    }
    for (int i = 0; i < n; i++)
        s->ystage[i] = s->c_used[i] * hlf;
    for (int st = 0; st < s->substeps; st++) {
        for (int i = 0; i < n; i++)
            b[i] = u[i] + s->ystage[i];
        for (int i = 0; i < n; i++) {             /* forward: L z = b */
            double sum = (double)b[i];
            for (int kk = 0; kk < i; kk++)
                sum -= (double)a[i * n + kk] * (double)b[kk];
            b[i] = (float)(sum / (double)a[i * n + i]);
        }
        for (int i = n - 1; i >= 0; i--) {        /* backward: L' u = z */
            double sum = (double)b[i];
            for (int kk = i + 1; kk < n; kk++)
                sum -= (double)a[kk * n + i] * (double)b[kk];
            b[i] = (float)(sum / (double)a[i * n + i]);
        }
        for (int i = 0; i < n; i++)
            u[i] = b[i];
    }
    for (int i = 0; i < n; i++)
        s->theta[i] = u[i];
}

/* keep sign * g_p >= min_abs (ch. IV.B); 1 if it acted */
static int gp_bound(cf32_state *s)
{
    const int last = s->npar - 1;
    double gp = (double)s->theta[last];
    if (s->gp_sign * gp < s->gp_min_abs) {
        double v = s->gp_sign * s->gp_min_abs;
        s->theta[last] = (float)v;
        s->uh[last] = (float)v;
        return 1;
    }
    return 0;
}

/* The vehicle shell's interface is float (slice A makes the whole channel float; until then the inputs are
 * widened exactly and the four members the shell shares, u u_raw y_model track_err, are float). */
float cf32_step(cf32_state *s, float y_in, float v_in, int adapt)
{
    const double y = (double)y_in, v = (double)v_in;
    if (!(isfinite(y) && isfinite(v))) {
        s->faults |= DAC_FAULT_INPUT;
        s->input_rejects += 1;
        return s->u;
    }
    const int n = s->n, nf = s->nf, np_ = s->npar;
    const double y_prev = s->first ? y : s->y_prev;
    const double u_prev = s->u;
    /* 1. regressor filters 1/(p* q)  (eq. 4-2) */
    filter(nf, s->f_phi, s->f_gy_prev, s->f_gy_now, s->w_y, s->tmp_f, y_prev, y);
    filter(nf, s->f_phi, s->f_gu, s->f_gu, s->w_u, s->tmp_f, u_prev, 0.0);
    /* 2. regressor phi and target x  (eq. 3-12) */
    for (int i = 0; i < n; i++) {
        s->phi[i] = s->w_y[nf - n + i];
        s->phi[n + i] = s->w_u[nf - n + i];
    }
    s->phi[2 * n] = (float)y;
    const float xf = dotf(s->q_coef, s->w_u + (nf - n - 1), n + 1);
    s->x = (double)xf;
    /* 3. weight filter for T and C  (eq. 3-11), double-word */
    weight_filter_dw(s, xf);
    if (s->tick % s->tc_hold == 0) {
        memcpy(s->t_used, s->tc_hi, sizeof(float) * (size_t)(np_ * np_));
        memcpy(s->c_used, s->tc_hi + np_ * np_, sizeof(float) * (size_t)np_);
    }
    /* 5a. control-law filters 1/q  (eq. 4-3) */
    filter(n, s->q_phi, s->q_gy_prev, s->q_gy_now, s->xq_y, s->tmp_f, y_prev, y);
    filter(n, s->q_phi, s->q_gu, s->q_gu, s->xq_u, s->tmp_f, u_prev, 0.0);
    /* 4. estimator */
    if (adapt) {
        const int sat = s->sat;
        const int freeze = s->sat_freeze && sat != 0;
        double u_old = 0.0;
        if (freeze) {
            memcpy(s->theta_prev, s->theta, sizeof(float) * (size_t)np_);
            memcpy(s->u_est_prev, s->uh, sizeof(float) * (size_t)np_);
            u_old = control(s, v);
        }
        implicit_step(s);
        if (s->gp_bound_on && gp_bound(s))
            s->gp_bound_hits += 1;
        if (freeze) {
            double u_new = control(s, v);
            if ((sat > 0 && u_new > u_old) || (sat < 0 && u_new < u_old)) {
                memcpy(s->theta, s->theta_prev, sizeof(float) * (size_t)np_);
                memcpy(s->uh, s->u_est_prev, sizeof(float) * (size_t)np_);
                s->sat_freezes += 1;
            } else {
                s->adapt_ticks += 1;
            }
        } else {
            s->adapt_ticks += 1;
        }
    }
    /* 5b. control law and saturation */
    double u_raw = control(s, v);
    double uu;
    if (!isfinite(u_raw)) {
        s->faults |= DAC_FAULT_OUTPUT;
        s->output_rejects += 1;
        u_raw = u_prev;          /* telemetry keeps the value actually used */
    }
    if (u_raw > s->u_max) {
        s->sat = 1;
        uu = s->u_max;
    } else if (u_raw < s->u_min) {
        s->sat = -1;
        uu = s->u_min;
    } else {
        s->sat = 0;
        uu = u_raw;
    }
    /* 6. reference model p*(0)/p*(s), ZOH in v */
    filter(s->nm, s->m_phi, s->m_g, s->m_g, s->m, s->tmp_f, s->v_prev, 0.0);
    const double y_model = (double)s->pstar0 * (double)s->m[s->nm - 1];
    s->y_model = (float)y_model;
    s->track_err = (float)(y - y_model);
    s->u_raw = (float)u_raw;
    s->u = (float)uu;
    s->y_prev = y;
    s->v_prev = v;
    s->first = 0;
    s->tick += 1;
    return s->u;
}
