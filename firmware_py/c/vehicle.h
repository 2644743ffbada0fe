/* The whole vehicle firmware step (firmware_py/vehicle/control.py::step) in C, for the native targets.
 *
 * One struct per build holds the scalar state and the pulled parameters and pointers to the arrays the
 * caller allocated: the segment table, last usable frame, reference point, error posture, commands, last
 * outputs, telemetry, |sensor| limits, sensor input and actuator output, all in the build's real type, and
 * the three channel states.  veh_state_f32 (the f32 build, cf32_state channels): every scalar and array
 * float, the step in single precision only.  veh_state (the fx32 build, cfx_state channels): double, as the
 * Python code on Python floats.  The structs and their ctypes mirrors (VehicleCStateF32, VehicleCState) are
 * generated from one Python table (layout.h).
 *
 * The step allocates nothing and does no I/O.  sin/cos are the firmware's own (fw_math.h: the same bits on
 * glibc, newlib and Python); the double build's float % and hypot follow CPython's algorithms.
 * FW_BUILD_F32 / FW_BUILD_FX32 declare (and vehicle.c compiles) one build only.
 */
#ifndef HOPFIELD_AUV_VEHICLE_H
#define HOPFIELD_AUV_VEHICLE_H

#include "layout.h"   /* veh_state, veh_state_f32, VEH_S_*, VEH_A_*, VEH_T_*, Mode and Fault enums */

#ifndef FW_BUILD_FX32
int64_t veh_sizeof_f32(void);
void vf32f_step(veh_state_f32 *st, int fresh);    /* the f32 build: one step */
void vf32f_telemetry(veh_state_f32 *st);          /* the telemetry vector from the state and st->act (fw.c's reset) */
float veh_wrap_pif(float a);                       /* exported for the tests */
#endif
#ifndef FW_BUILD_F32
int64_t veh_sizeof(void);
void vfxd_step(veh_state *st, int fresh);         /* the fx32 build: one step */
void vfxd_telemetry(veh_state *st);              /* the telemetry vector from the state and st->act (fw.c's reset) */
double veh_wrap_pi(double a);                      /* exported for the tests */
double veh_py_hypot(double x, double y);
#endif

#endif
