/* c-fx32 target: state of the fixed-point DAC channel (see channel_fx32.c).
 * The signals, coefficients, formats and LDL' factors are 32-bit words in W at the offsets off[] (CFX_* regions);
 * the accumulator scratch is B, the kernel plans (constants at koff[]: 64-bit half-LSBs and bounds) are K; the
 * struct, the enums and the ctypes mirror are generated from the Python tables (layout.h, targets/c_layout.py). */
#ifndef HOPFIELD_AUV_CHANNEL_FX_H
#define HOPFIELD_AUV_CHANNEL_FX_H

#include "layout.h"   /* cfx_state, CFX_SIG_*, CFX_* offsets, CFX_K_* kernels, CFX_GUARD */

int64_t cfx_sizeof(void);
void cfx_reset(cfx_state *st);
double cfx_step(cfx_state *st, double y, double v, int adapt);

#endif
