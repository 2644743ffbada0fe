/* c-fx32 target: state of the fixed-point DAC channel (see channel_fx32.c).
 * Every array lives in one int64 buffer B at the offsets off[] (CFX_* regions) and koff[] (kernels); the
 * struct, the enums and the ctypes mirror are generated from the Python tables (layout.h, targets/c_layout.py). */
#ifndef HOPFIELD_AUV_CHANNEL_FX_H
#define HOPFIELD_AUV_CHANNEL_FX_H

#include "layout.h"   /* cfx_state, CFX_SIG_*, CFX_* offsets, CFX_K_* kernels, CFX_GUARD */

int64_t cfx_sizeof(void);
void cfx_reset(cfx_state *st);
double cfx_step(cfx_state *st, double y, double v, int adapt);

#endif
