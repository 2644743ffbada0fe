/* The whole vehicle firmware step (firmware_py/vehicle/firmware.py::step) in C, for the native targets.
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
 * The ctypes mirror in firmware_py/targets/native.py (VehicleCState) lists the fields in this order.
 */
#ifndef HOPFIELD_AUV_VEHICLE_H
#define HOPFIELD_AUV_VEHICLE_H

#include <stdint.h>

#define VEH_ABI_VERSION 1
#define VEH_N_SENS 14
#define VEH_N_ACT 5
#define VEH_N_TELEM 66
#define VEH_SEG_COLS 8

/* modes and fault bits (firmware_py.vehicle.firmware.Mode, Fault) */
enum { VEH_BOOT = 0, VEH_STANDBY = 1, VEH_MISSION = 2, VEH_FAILSAFE = 3 };
enum { VEH_F_LOSS = 1, VEH_F_STALE = 2, VEH_F_NONFINITE = 4, VEH_F_RANGE = 8, VEH_F_TEST = 16, VEH_F_CHANNEL = 32,
       VEH_F_JUMP = 64, VEH_F_CONFLICT = 128 };
#define VEH_KIND_WAYPOINTS 1
#define VEH_CH_FAULT_OUTPUT 2

typedef struct {
    /* pulled parameters (written by Python's _pull_params) */
    double ts, kx, ky, kpsi, kz, r0, u_cmd_min, u_cmd_max, r_cmd_max, zdot_cmd_max;
    double surf_max, rpm_min, rpm_max, spd_unit, adp_min_speed;
    double sns_speed, sns_rate, sns_pos, sns_zmin, sns_zmax, sns_tilt, sns_zdot;
    double sns_acc, sns_angacc, sns_vel_tol, sns_rate_tol, sns_pos_tol, sns_att_tol;   /* per-tick bounds */
    /* scalar state (doubles) */
    double mission_t, z_prev, y_crs, y_dep, y_spd;
    /* integer parameters and state (booleans 0/1) */
    int64_t zdot_mode, wd_stale, wd_recov, wd_resume, param_version, rebuild_pending;
    int64_t mode, armed, faults_active, faults_latched, tick, mission_ticks, mission_clock, mission_index;
    int64_t failsafe_from_mission, bad_ticks, good_ticks, input_rejects, stale_ticks, watchdog_trips;
    /* have_z, z_age: a last accepted frame (sens) exists, ticks since it (the plausibility reference) */
    int64_t overflow_count, adapting, have_z, z_age, n_seg, mission_kind, abi;
    /* arrays in the image's dtype: seg (n x 8 row-major), sens (14), ref (7), err (4), cmd (3), out (5) */
    void *seg, *sens, *ref, *err, *cmd, *out;
    /* float64 arrays: telemetry (66), sns_lim (14), sensor input (14), actuator output (5) */
    double *telemetry, *sns_lim, *sens_in, *act;
    /* channel states (cf32_state* or cfx_state*) */
    void *crs, *dep, *spd;
} veh_state;

int64_t veh_sizeof(void);
/* one step (after Python's parameter-version check); channel build x dtype of the image's arrays */
void vf32f_step(veh_state *st, int fresh);
void vf32d_step(veh_state *st, int fresh);
void vfxd_step(veh_state *st, int fresh);
/* the scalar helpers, exported for the tests */
double veh_wrap_pi(double a);
double veh_py_hypot(double x, double y);

#endif
