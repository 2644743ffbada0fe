/* c-fx32 target: state of the fixed-point DAC channel (see channel_fx32.c).
 * The signals, coefficients, formats and LDL' factors are 32-bit words in W at the offsets off[] (CFX_* regions);
 * the accumulator scratch is B, the kernel plans (constants at koff[]: 64-bit half-LSBs and bounds) are K; the
 * struct, the enums and the ctypes mirror are generated from the Python tables (layout.h, targets/c_layout.py).
 * Integer only: the interface is words (fw_fx.h) with the caller's fractions. */
#ifndef HOPFIELD_AUV_CHANNEL_FX_H
#define HOPFIELD_AUV_CHANNEL_FX_H

#include "layout.h"   /* cfx_state, CFX_SIG_*, CFX_* offsets, CFX_K_* kernels, CFX_GUARD */

int64_t cfx_sizeof(void);
void cfx_reset(cfx_state *st);
/* One step: y, v words of fractions f_y, f_v (FX_NAN: rejected, FAULT_INPUT, the previous u); returns u_k (after
 * the integer actuator limits) as a word of fraction f_u, saturated.  Word views afterwards: u_q, u_raw_q
 * (fraction f_u of the state), y_model_q, track_err_q (f_ym), theta in W[off[CFX_THETA]] (fractions in
 * W[off[CFX_FTH]]). */
int32_t cfx_step_q(cfx_state *st, int32_t y, int f_y, int32_t v, int f_v, int adapt, int f_u);
/* the applied actuator value (bumpless transfer) as a word of fraction f_u: u_q, u_raw_q (saturated, counted
 * as 'u'), sat 0 */
void cfx_set_u_q(cfx_state *st, int32_t u, int f_u);

#endif
