/* One DAC channel (thesis eq. 2-13..2-17, 3-11, 3-12, 4-1..4-3) in float32, the c-f32 target.
 *
 * The same per-tick algorithm as firmware_py/dac/channel.py with dtype float32 and compensated_tc
 * (double-word T and C), the implicit (backward-Euler) Hopfield network with a linear neuron and the
 * g_p bound of firmware_py/estimators/hopfield.py.  The arithmetic mirrors the Python f32 target
 * operation by operation: array operations in float (one rounding per operation, dot products left
 * to right, no fused multiply-add: build with -ffp-contract=off, never -ffast-math), the scalar parts
 * the Python code does on Python floats (Cholesky and triangular solves, control law, saturation,
 * reference-model output) in double.
 *
 * The state is one struct; its arrays are pointers into one float buffer the caller allocates once
 * (cf32_layout gives its size and sets the pointers).  cf32_step allocates nothing.
 * The ctypes mirror in firmware_py/targets/native.py must list the fields in this order.
 */
#ifndef HOPFIELD_AUV_CHANNEL_F32_H
#define HOPFIELD_AUV_CHANNEL_F32_H

#include <stdint.h>

#define CF32_FAULT_INPUT 1
#define CF32_FAULT_OUTPUT 2
#define CF32_ABI_VERSION 1

typedef struct {
    /* outputs and per-tick scalars (doubles: the Python code keeps them as Python floats) */
    double u, u_raw, x, y_model, track_err, y_prev, v_prev;
    /* limits and g_p bound */
    double u_min, u_max, gp_min_abs, gp_sign;
    /* counters */
    int64_t tick, input_rejects, output_rejects, gp_bound_hits, sat_freezes, adapt_ticks;
    int32_t sat, faults, first, abi;
    /* dimensions and switches */
    int32_t n, nf, npar, nm, tc_hold, sat_freeze, gp_bound_on, substeps;
    /* float32 scalar constants */
    float pstar0, tc_decay, tc_gain, decay_hi, decay_lo, h, lam, pad0;
    /* constants (filled by the loader from the image) */
    float *f_phi, *f_gy_prev, *f_gy_now, *f_gu;   /* regressor filter 1/(p* q): nf x nf, nf, nf, nf */
    float *q_phi, *q_gy_prev, *q_gy_now, *q_gu;   /* control-law filter 1/q: n x n, n, n, n */
    float *m_phi, *m_g;                           /* reference model: nm x nm, nm */
    float *q_coef, *theta0;                       /* n + 1, npar */
    /* signals */
    float *w_y, *w_u, *xq_y, *xq_u, *m, *phi;
    float *tc_hi, *tc_lo, *tc_inc;                /* packed [T row-major, C], npar^2 + npar each */
    float *t_used, *c_used;                       /* held T (npar x npar) and C (npar) */
    float *theta, *uh;                            /* neuron outputs V = theta and inputs U */
    float *chol, *tmp, *ystage, *theta_prev, *u_est_prev, *tmp_f;
} cf32_state;

int64_t cf32_sizeof(void);
int64_t cf32_layout(cf32_state *s, float *base);
void cf32_reset(cf32_state *s);
double cf32_step(cf32_state *s, double y, double v, int adapt);

#endif
