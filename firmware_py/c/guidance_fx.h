/* Integer-only guidance of the fx32 build: firmware_py/guidance/fx.py in C, bit for bit.
 *
 * Words of the fraction lengths FX_F_* (layout.h, from firmware_py/vehicle/fx_formats.py): sine and cosine
 * (F_UNIT), angle wrap into [-GFX_PI_W, GFX_PI_W) (F_ANGLE_RAD), range, the reference point at mission time,
 * the error posture (thesis eq. 4-9) and Kanayama's commands (eq. 4-8).  int32 words, int64 products and
 * accumulators, the 64-bit division of fx_div; no float or double (fw_fx.h's arithmetic).
 */
#ifndef HOPFIELD_AUV_GUIDANCE_FX_H
#define HOPFIELD_AUV_GUIDANCE_FX_H

#include <stdint.h>

#include "fw_fx.h"
#include "layout.h"

/* pi as the nearest F_ANGLE_RAD word (pi 2^28 + 0.47): wrapped angles lie in [-GFX_PI_W, GFX_PI_W) */
#define GFX_PI_W ((int32_t)843314857)

/* (sin a, cos a) as F_UNIT words of the F_ANGLE_RAD word a (any int32); <= 1 LSB */
void gfx_sincos(int32_t a, int32_t *s, int32_t *c);
/* the F_ANGLE_RAD angle a (int64) wrapped into [-GFX_PI_W, GFX_PI_W); |a| > 2^61 clamped first */
int32_t gfx_wrap_pi(int64_t a);
/* sqrt(dx^2 + dy^2) of two words of one fraction, nearest, saturated */
int32_t gfx_hypot(int32_t dx, int32_t dy);
/* reference point at the mission time word t_q (F_TIME_S) from the int32 segment table seg_q (rows x
 * VEH_SEG_COLS, fractions FX_SEG_FRAC_INIT); out: x, y (F_POS_FT), z (F_DEPTH_FT), psi (F_ANGLE_RAD, wrapped),
 * u (F_SPEED_FPS), r (F_RATE_RPS), zdot (F_SPEED_FPS); returns the segment index */
int gfx_reference_at(const int32_t *seg_q, int n_seg, int32_t t_q, int32_t out[7]);
/* error posture (eq. 4-9): out x_e, y_e (F_POS_FT), psi_e (F_ANGLE_RAD, wrapped), z_e (F_DEPTH_FT) */
void gfx_error_posture(int32_t x, int32_t y, int32_t z, int32_t psi, int32_t ref_x, int32_t ref_y, int32_t ref_z,
                       int32_t ref_psi, int32_t r0, int32_t out[4]);
/* Kanayama commands (eq. 4-8): gains F_GAIN; out u_cmd (F_SPEED_FPS), r_cmd (F_RATE_RPS), zdot_cmd
 * (F_SPEED_FPS), limited to [u_min, u_max], +-r_max, +-zdot_max (limit words in [FX_MIN, FX_MAX], not FX_NAN) */
void gfx_commands(const int32_t err[4], int32_t u_ref, int32_t r_ref, int32_t zdot_ref, int32_t kx, int32_t ky,
                  int32_t kpsi, int32_t kz, int32_t u_min, int32_t u_max, int32_t r_max, int32_t zdot_max,
                  int32_t out[3]);

#endif
