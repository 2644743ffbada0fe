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
 * The struct and its ctypes mirror are generated from one Python table (layout.h, firmware_py/targets/c_layout.py).
 */
#ifndef HOPFIELD_AUV_CHANNEL_F32_H
#define HOPFIELD_AUV_CHANNEL_F32_H

#include "layout.h"   /* cf32_state: generated from firmware_py/targets/c_layout.py */

int64_t cf32_sizeof(void);
int64_t cf32_layout(cf32_state *s, float *base);
void cf32_reset(cf32_state *s);
float cf32_step(cf32_state *s, float y, float v, int adapt);

#endif
