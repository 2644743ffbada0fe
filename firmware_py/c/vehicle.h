/* The whole vehicle firmware step (firmware_py/vehicle/control.py::step) in C, for the native targets.
 *
 * One struct holds the scalar state and the pulled parameters (every field 8 bytes: no padding) and
 * pointers to the arrays Python preallocated: the segment table, last usable frame, reference point,
 * error posture, commands and last outputs in the image's dtype (REAL: float for c-f32, double for
 * c-fx32), the float64 telemetry vector, the |sensor| limits, the sensor input and actuator output
 * buffers, and the three channel states (cf32_state or cfx_state).
 *
 * vehicle.c is compiled as three instances (cf32 channels on float or double arrays, cfx channels on double
 * arrays).  The step allocates nothing and does no I/O.  Scalar arithmetic is in double
 * as the Python code does it on Python floats, operation by operation; sin/cos are glibc's (what
 * Python's math module calls), float % and math.hypot follow CPython's algorithms.
 * The struct and its ctypes mirror (VehicleCState) are generated from one Python table (layout.h).
 */
#ifndef HOPFIELD_AUV_VEHICLE_H
#define HOPFIELD_AUV_VEHICLE_H

#include "layout.h"   /* veh_state, VEH_S_*, VEH_A_*, VEH_T_*, Mode and Fault enums */

int64_t veh_sizeof(void);
/* one step (after Python's parameter-version check); channel build x dtype of the image's arrays */
void vf32f_step(veh_state *st, int fresh);
void vf32d_step(veh_state *st, int fresh);
void vfxd_step(veh_state *st, int fresh);
/* the telemetry vector from the state and st->act (fw.c's reset: control.py::_telemetry with act = out) */
void vf32f_telemetry(veh_state *st);
void vf32d_telemetry(veh_state *st);
void vfxd_telemetry(veh_state *st);
/* the scalar helpers, exported for the tests */
double veh_wrap_pi(double a);
double veh_py_hypot(double x, double y);

#endif
