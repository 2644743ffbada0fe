/* c-fx32 target: state of the fixed-point DAC channel (see channel_fx32.c).
 * Every array lives in one int64 buffer B at the offsets off[] (CFX_* below) and koff[] (kernels);
 * the ctypes mirror in firmware_py/targets/native.py must list the fields and the enums in this order. */
#ifndef HOPFIELD_AUV_CHANNEL_FX_H
#define HOPFIELD_AUV_CHANNEL_FX_H

#include <stdint.h>

#define CFX_FAULT_INPUT 1
#define CFX_FAULT_OUTPUT 2
#define CFX_GUARD 16          /* accumulator fraction bits below the output LSB (implicit solve) */

/* overflow counter index of each signal: firmware_py.targets.float_channel.SIGNALS */
enum { CFX_SIG_Y, CFX_SIG_V, CFX_SIG_U, CFX_SIG_W_Y, CFX_SIG_W_U, CFX_SIG_XQ_Y, CFX_SIG_XQ_U, CFX_SIG_M_, CFX_SIG_X,
       CFX_SIG_T, CFX_SIG_C, CFX_SIG_GPHI, CFX_SIG_GX, CFX_SIG_DTHETA, CFX_SIG_THETA, CFX_SIG_U_RAW, CFX_SIG_PV,
       CFX_SIG_Y_MODEL, CFX_SIG_M, CFX_SIG_E, CFX_SIG_L, CFX_SIG_D, CFX_SIG_B, CFX_SIG_Z, CFX_SIG_YD, CFX_NSIG };

/* array offsets: constants first, then the state [STATE0, STATE1) that reset zeroes */
enum { CFX_AY, CFX_AU, CFX_AQY, CFX_AQU, CFX_AM, CFX_QC, CFX_CONSTS, CFX_THETA0, CFX_FM, CFX_FE, CFX_FL, CFX_FD,
       CFX_FT, CFX_FC, CFX_FTH, CFX_FB, CFX_FZ, CFX_FYD,
       CFX_STATE0, CFX_ZY, CFX_ZU, CFX_ZQY, CFX_ZQU, CFX_ZM, CFX_PHI, CFX_XR, CFX_GPHI, CFX_GX, CFX_TMAT, CFX_CVEC,
       CFX_TC_AUG, CFX_ZC, CFX_THETA, CFX_THETA_PREV, CFX_UR, CFX_YMR, CFX_YPREV, CFX_VPREV, CFX_MI, CFX_EI,
       CFX_LI, CFX_DI, CFX_XI, CFX_ACC, CFX_STATE1, CFX_NOFF };

/* kernels (parameters from fixedpoint/kernels.py MatVec / Terms) */
enum { CFX_K_Y, CFX_K_U, CFX_K_QY, CFX_K_QU, CFX_K_M, CFX_K_X, CFX_K_CTL, CFX_K_GPHI, CFX_K_GX, CFX_K_T, CFX_K_C,
       CFX_K_PV, CFX_K_YM, CFX_NK };

typedef struct {
    double u, u_raw, x, y_model, track_err, u_min, u_max, u_scale, x_scale, ym_scale, q_big;
    double q_xbig[3], q_hi_f[3], q_lo_f[3];                 /* quantizers of y, v, u */
    int64_t tick, input_rejects, output_rejects, gp_bound_hits, sat_freezes, adapt_ticks;
    int64_t ovf_total;      /* sum of ovf[0..CFX_NSIG), refreshed at the end of every step (telemetry) */
    int64_t hi_w, lo_w, u_lo, u_hi, gp_min, gp_sign, hl_raw, hl_frac;
    int64_t q_hi[3], q_frac[3], q_hi_exact[3];
    int32_t sat, faults, first, abi, n, nf, npar, nm, tc_hold, sat_freeze, gp_bound_on, substeps;
    int64_t off[CFX_NOFF], koff[CFX_NK], kanyl[CFX_NK];
    int64_t *B;             /* the int64 buffer */
    int64_t *ovf;           /* OverflowCounters.counts (CFX_NSIG) */
    double *theta;          /* float view of theta for telemetry (npar) */
    const double *theta_scale;
} cfx_state;

int64_t cfx_sizeof(void);
void cfx_reset(cfx_state *st);
double cfx_step(cfx_state *st, double y, double v, int adapt);

#endif
