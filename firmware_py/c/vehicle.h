/* The whole vehicle firmware step (firmware_py/vehicle/control.py::step) in C, for the native targets.
 *
 * One struct per build holds the scalar state and the pulled parameters.  veh_state_f32 (the f32 build,
 * vehicle.c, cf32_state channels): every scalar and array float (pointers to the arrays the caller allocated),
 * the step in single precision only.  veh_state_fx (the fx32 build, vehicle_fx32.c, cfx_state channels): the
 * integer shell, int32 words of the fractions of firmware_py/vehicle/fx_formats.py (FX_F_* in layout.h) and
 * int64 counters, its arrays inline but the segment table (the caller's); sensors in SENSOR_FRAC words,
 * actuators out in ACTUATOR_FRAC words, telemetry_q[i] with the fraction tel_frac[i].  The structs and their
 * ctypes mirrors (VehicleCStateF32, VehicleCStateFx) are generated from one Python table (layout.h).
 *
 * The steps allocate nothing and do no I/O.  FW_BUILD_F32 / FW_BUILD_FX32 declare one build only.
 */
#ifndef HOPFIELD_AUV_VEHICLE_H
#define HOPFIELD_AUV_VEHICLE_H

#include "layout.h"   /* veh_state_fx, veh_state_f32, VEH_S_*, VEH_A_*, VEH_T_*, Mode and Fault enums, FX_F_* */

#ifndef FW_BUILD_FX32
int64_t veh_sizeof_f32(void);
void vf32f_step(veh_state_f32 *st, int fresh);    /* the f32 build: one step */
void vf32f_telemetry(veh_state_f32 *st);          /* the telemetry vector from the state and st->act (fw.c's reset) */
float veh_wrap_pif(float a);                       /* exported for the tests */
#endif
#ifndef FW_BUILD_F32
int64_t veh_sizeof_fx(void);
/* the fx32 build: one step on words (control_fx.step_q); sens_q read only when fresh */
void vfx_step(veh_state_fx *st, const int32_t sens_q[VEH_N_SENS], int fresh, int32_t act_q[VEH_N_ACT]);
/* the word state's reset (control_fx.reset_q: after the caller reset the channels and the scalar state) */
void vfx_reset(veh_state_fx *st);
/* the telemetry words from the state and st->out_q (fw.c's reset, commands) */
void vfx_telemetry(veh_state_fx *st);
/* safe outputs into out_q: surfaces 0, shaft rpm_min (fw.c's failsafe commands) */
void vfx_safe_outputs(veh_state_fx *st);
#endif

#endif
