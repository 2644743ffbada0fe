/* Vehicle firmware step in C (see vehicle.h): sensor check, watchdog, depth rate (eq. 4-10, 4-11), mode
 * manager, reference point, Kanayama path follower (eq. 4-8, 4-9), three DAC channel steps, output guard
 * and telemetry, operation by operation as firmware_py/vehicle/control.py::step.
 *
 * This file is a template (it includes itself with VEH_BODY defined), instantiated for the f32 build:
 * vf32f_step (cf32 channels, veh_state_f32, every scalar and array float, single precision only: compiles with
 * -Wdouble-promotion -Wfloat-conversion -Werror and calls no soft-double helper on a Cortex-M4F).  sin/cos are
 * the firmware's own (fw_math.h), not libm's, so the bits do not depend on the C library.  The fx32 build's
 * shell is vehicle_fx32.c (integer only); with FW_BUILD_FX32 this file compiles to nothing.
 * Build: gcc -O2 -std=c99 -ffp-contract=off (no fused multiply-add, as Python's float arithmetic). */
#ifndef VEH_BODY
#ifndef FW_BUILD_FX32              /* the fx32 build's shell is vehicle_fx32.c (integer only) */

#include <float.h>
#include <math.h>

#include "channel_f32.h"
#include "fw_math.h"
#include "vehicle.h"

int64_t veh_sizeof_f32(void) { return (int64_t)sizeof(veh_state_f32); }

/* wrap_pi in single precision (path_follower.py::wrap_pi_f32): Python's % semantics with fmodf, copysignf */
float veh_wrap_pif(float a)
{
    const float pi = 3.14159274f;               /* pi rounded to float */
    const float w = 2.0f * pi;
    float m = fmodf(a + pi, w);
    if (m != 0.0f) {
        if ((w < 0.0f) != (m < 0.0f))
            m += w;
    } else {
        m = copysignf(0.0f, w);
    }
    return m - pi;
}

/* the f32 build's hypot: sqrtf of the float sum of squares (|x|, |y| <= SNS_POS_MAX: no overflow) */
static float hypotf_plain(float x, float y) { return sqrtf(x * x + y * y); }

static float clampf(float v, float lo, float hi) { return v < lo ? lo : (v > hi ? hi : v); }

/* ---- f32 build: float everywhere ---- */
#define VEH_BODY 1
#define VST veh_state_f32
#define VR float
#define VC(x) x##f                   /* float literal */
#define VABS fabsf
#define VSINCOS fw_sincosf
#define VWRAP veh_wrap_pif
#define VHYPOT hypotf_plain
#define VCLAMP clampf
#define VCH cf32_state
#define VCH_STEP cf32_step
#define VCH_OVF(c) 0                 /* float targets: IEEE floats do not saturate */
#define VNAME(x) vf32f_##x
#include "vehicle.c"
#undef VEH_BODY
#undef VST
#undef VR
#undef VC
#undef VABS
#undef VSINCOS
#undef VWRAP
#undef VHYPOT
#undef VCLAMP
#undef VCH
#undef VCH_STEP
#undef VCH_OVF
#undef VNAME

#endif

#else  /* ------------------------------------------------------------------------- template body */

/* firmware.py::_check_sensors: 0 if usable, else the fault bit (the first failing rule): static limits, then
 * the per-tick bounds against the last accepted frame (sens, accepted z_age + 1 ticks ago) */
static int64_t VNAME(check_sensors)(const VST *st, const VR *s)
{
    int ok = 1;
    for (int i = 0; i < VEH_N_SENS; i++)
        ok &= VABS(s[i]) <= st->sns_lim[i];         /* NaN, inf fail: the limits are finite */
    VR z = s[VEH_S_Z_FT];
    if (!(ok && st->sns_zmin <= z && z <= st->sns_zmax)) {
        for (int i = 0; i < VEH_N_SENS; i++)
            if (!isfinite(s[i]))
                return VEH_F_SENSOR_NONFINITE;
        VR sp = st->sns_speed, ra = st->sns_rate;
        for (int i = 0; i < 3; i++)
            if (VABS(s[i]) > sp)
                return VEH_F_SENSOR_RANGE;
        if (VABS(s[VEH_S_P_RPS]) > ra || VABS(s[VEH_S_Q_RPS]) > ra || VABS(s[VEH_S_R_RPS]) > ra
            || VABS(s[VEH_S_PSIDOT_RPS]) > ra)
            return VEH_F_SENSOR_RANGE;
        if (VABS(s[VEH_S_X_FT]) > st->sns_pos || VABS(s[VEH_S_Y_FT]) > st->sns_pos)
            return VEH_F_SENSOR_RANGE;
        if (z < st->sns_zmin || z > st->sns_zmax)
            return VEH_F_SENSOR_RANGE;
        if (VABS(s[VEH_S_PHI_RAD]) > st->sns_tilt || VABS(s[VEH_S_THETA_RAD]) > st->sns_tilt)
            return VEH_F_SENSOR_RANGE;
        if (VABS(s[VEH_S_PSI_RAD]) > VC(1e4) || VABS(s[VEH_S_ZDOT_FPS]) > st->sns_zdot)
            return VEH_F_SENSOR_RANGE;
    }
    if (!st->have_z)
        return 0;                                   /* first frame since boot/reset: the new reference */
    VR dt = st->ts * (VR)(st->z_age + 1);
    if (VABS((z - st->z_prev) / dt) > st->sns_zdot) /* depth rate by difference (eq. 4-11) */
        return VEH_F_SENSOR_JUMP;
    const VR *r = st->sens;
    /* bound = rate * dt + tolerance, as firmware.py's sns_jrate * dt + sns_jtol element-wise */
    VR lv = st->sns_acc * dt + st->sns_vel_tol, lw = st->sns_angacc * dt + st->sns_rate_tol;
    VR lp = st->sns_speed * dt + st->sns_pos_tol, la = st->sns_rate * dt + st->sns_att_tol;
    ok = VABS(s[VEH_S_U_FPS] - r[VEH_S_U_FPS]) <= lv;
    ok &= VABS(s[VEH_S_V_FPS] - r[VEH_S_V_FPS]) <= lv;
    ok &= VABS(s[VEH_S_W_FPS] - r[VEH_S_W_FPS]) <= lv;
    ok &= VABS(s[VEH_S_ZDOT_FPS] - r[VEH_S_ZDOT_FPS]) <= lv;
    ok &= VABS(s[VEH_S_P_RPS] - r[VEH_S_P_RPS]) <= lw;
    ok &= VABS(s[VEH_S_Q_RPS] - r[VEH_S_Q_RPS]) <= lw;
    ok &= VABS(s[VEH_S_R_RPS] - r[VEH_S_R_RPS]) <= lw;
    ok &= VABS(s[VEH_S_PSIDOT_RPS] - r[VEH_S_PSIDOT_RPS]) <= lw;
    ok &= VABS(s[VEH_S_X_FT] - r[VEH_S_X_FT]) <= lp;
    ok &= VABS(s[VEH_S_Y_FT] - r[VEH_S_Y_FT]) <= lp;
    ok &= VABS(s[VEH_S_PHI_RAD] - r[VEH_S_PHI_RAD]) <= la;
    ok &= VABS(s[VEH_S_THETA_RAD] - r[VEH_S_THETA_RAD]) <= la;
    ok &= VABS(VWRAP(s[VEH_S_PSI_RAD] - r[VEH_S_PSI_RAD])) <= la;   /* heading: the short way round */
    return ok ? 0 : VEH_F_SENSOR_JUMP;
}

/* guidance/reference.py::reference_at */
static int64_t VNAME(reference_at)(const VR *seg, int64_t n_seg, VR t_s, VR *out)
{
    int64_t i = 0;
    while (i + 1 < n_seg && t_s >= seg[(i + 1) * VEH_SEG_COLS])
        i++;
    const VR *row = seg + i * VEH_SEG_COLS;
    VR t0 = row[0], x = row[1], y = row[2], z = row[3], psi = row[4], u = row[5], r = row[6], zd = row[7];
    VR dt = t_s - t0;
    if (dt < VC(0.0)) {             /* before the mission's first time: wait at the start */
        dt = VC(0.0); u = VC(0.0); r = VC(0.0); zd = VC(0.0);
    }
    VR s0, c0;
    VSINCOS(psi, &s0, &c0);
    if (VABS(r) * dt > VC(1e-9)) {
        VR p1 = psi + r * dt, s1, c1;
        VSINCOS(p1, &s1, &c1);
        out[0] = x + u / r * (s1 - s0);
        out[1] = y - u / r * (c1 - c0);
        out[3] = p1;
    } else {
        out[0] = x + u * dt * c0;
        out[1] = y + u * dt * s0;
        out[3] = psi;
    }
    out[2] = z + zd * dt;
    out[4] = u;
    out[5] = r;
    out[6] = zd;
    return i;
}

/* firmware.py::_track: filters follow the plant with frozen theta while the output is not applied */
static void VNAME(track)(VCH *c, VR y, VR u_applied)
{
    VCH_STEP(c, y, y, 0);
    c->u = u_applied;
    c->u_raw = u_applied;
    c->sat = 0;
}

static void VNAME(safe_outputs)(VST *st)
{
    VR *o = st->out;
    o[0] = VC(0.0); o[1] = VC(0.0); o[2] = VC(0.0); o[3] = VC(0.0);
    o[4] = st->rpm_min;
}

/* firmware.py::_telemetry (with the actuator outputs of this step); exported for fw.c's reset */
void VNAME(telemetry)(VST *st)
{
    VR *t = st->telemetry;
    const VR *s = st->sens, *r = st->ref, *e = st->err, *cm = st->cmd;
    t[VEH_T_TICK] = (VR)st->tick;
    t[VEH_T_T_S] = (VR)st->tick * st->ts;
    t[VEH_T_MISSION_T_S] = st->mission_t;
    t[VEH_T_MODE] = (VR)st->mode;
    t[VEH_T_ARMED] = st->armed ? VC(1.0) : VC(0.0);
    t[VEH_T_FAULTS_ACTIVE] = (VR)st->faults_active;
    t[VEH_T_FAULTS_LATCHED] = (VR)st->faults_latched;
    t[VEH_T_X_FT] = s[VEH_S_X_FT]; t[VEH_T_Y_FT] = s[VEH_S_Y_FT]; t[VEH_T_Z_FT] = s[VEH_S_Z_FT];
    t[VEH_T_PSI_RAD] = s[VEH_S_PSI_RAD]; t[VEH_T_U_FPS] = s[VEH_S_U_FPS];
    for (int k = 0; k < 7; k++) t[VEH_T_REF_X_FT + k] = r[k];       /* x y z psi u r zdot */
    t[VEH_T_REF_PSI_RAD] = VWRAP(r[3]);
    for (int k = 0; k < 4; k++) t[VEH_T_ERR_X_FT + k] = e[k];       /* x y psi z */
    t[VEH_T_RANGE_FT] = VHYPOT(r[0] - s[VEH_S_X_FT], r[1] - s[VEH_S_Y_FT]);
    for (int k = 0; k < 3; k++) t[VEH_T_U_CMD_FPS + k] = cm[k];     /* u r zdot */
    VCH *chs[3] = {(VCH *)st->crs, (VCH *)st->dep, (VCH *)st->spd};
    VR ys[3] = {st->y_crs, st->y_dep, st->y_spd};
    int64_t gp = 0, sf = 0, ovf = 0;
    for (int k = 0; k < 3; k++) {
        VCH *c = chs[k];
        VR *tc = t + k * VEH_T_CH_STRIDE;           /* the crs_* names index every channel's block */
        tc[VEH_T_CRS_H1] = (VR)c->theta[0]; tc[VEH_T_CRS_K1] = (VR)c->theta[1]; tc[VEH_T_CRS_GP] = (VR)c->theta[2];
        tc[VEH_T_CRS_Y] = ys[k];
        tc[VEH_T_CRS_Y_MODEL] = c->y_model;
        tc[VEH_T_CRS_TRACK_ERR] = c->track_err;
        tc[VEH_T_CRS_U_RAW] = c->u_raw * (k == 2 ? st->spd_unit : VC(1.0));
        tc[VEH_T_CRS_SAT] = (VR)c->sat;
        gp += c->gp_bound_hits;
        sf += c->sat_freezes;
        ovf += VCH_OVF(c);
    }
    for (int k = 0; k < VEH_N_ACT; k++) t[VEH_T_ACT_STERN_RUDDER_RAD + k] = st->act[k];
    t[VEH_T_ADAPTING] = st->adapting ? VC(1.0) : VC(0.0);
    t[VEH_T_INPUT_REJECTS] = (VR)st->input_rejects;
    t[VEH_T_STALE_TICKS] = (VR)st->stale_ticks;
    t[VEH_T_WATCHDOG_TRIPS] = (VR)st->watchdog_trips;
    t[VEH_T_GP_BOUND_HITS] = (VR)gp;
    t[VEH_T_SAT_FREEZES] = (VR)sf;
    st->overflow_count = ovf;
    t[VEH_T_OVERFLOW_COUNT] = (VR)ovf;
    int64_t cur = st->mission_kind == VEH_KIND_WAYPOINTS ? st->mission_index + 1 : st->mission_index;
    t[VEH_T_MISSION_INDEX] = (VR)(cur < st->n_seg - 1 ? cur : st->n_seg - 1);
    t[VEH_T_REBUILD_PENDING] = st->rebuild_pending ? VC(1.0) : VC(0.0);
    t[VEH_T_PARAM_VERSION] = (VR)st->param_version;
}

/* control.py::step (the parameter pick-up is done by the application layer before the call); the sensor
 * frame is st->sens_in (read only when fresh), the guarded actuator outputs go to st->act. */
void VNAME(step)(VST *st, int fresh)
{
    VR *sens = st->sens, *ref = st->ref, *err = st->err, *cmd = st->cmd, *o = st->out;
    VCH *crs = (VCH *)st->crs, *dep = (VCH *)st->dep, *spd = (VCH *)st->spd;
    /* --- sensor check and watchdog --- */
    int usable = 0;
    if (fresh) {
        int64_t bad = VNAME(check_sensors)(st, st->sens_in);
        if (bad) {
            st->input_rejects += 1;
            st->faults_latched |= bad;
        } else {
            usable = 1;
        }
    } else {
        st->stale_ticks += 1;
        st->faults_latched |= VEH_F_SENSOR_STALE;
    }
    if (usable) {
        for (int i = 0; i < VEH_N_SENS; i++) sens[i] = st->sens_in[i];
        st->bad_ticks = 0;
        st->good_ticks += 1;
    } else {
        st->bad_ticks += 1;
        st->good_ticks = 0;
    }
    if (st->mode != VEH_BOOT) {
        if (st->bad_ticks >= st->wd_stale && !(st->faults_active & VEH_F_SENSOR_LOSS)) {
            st->faults_active |= VEH_F_SENSOR_LOSS;
            st->faults_latched |= VEH_F_SENSOR_LOSS;
            st->watchdog_trips += 1;
        } else if ((st->faults_active & VEH_F_SENSOR_LOSS) && st->good_ticks >= st->wd_recov) {
            st->faults_active &= ~(int64_t)VEH_F_SENSOR_LOSS;
        }
    }
    /* depth rate by difference (eq. 4-11) from the last two usable frames */
    VR zdot_diff = VC(0.0);
    if (usable) {
        VR z = sens[VEH_S_Z_FT];
        st->z_age += 1;
        zdot_diff = st->have_z ? (z - st->z_prev) / (st->ts * (VR)st->z_age) : sens[VEH_S_ZDOT_FPS];
        st->have_z = 1;
        st->z_prev = z;
        st->z_age = 0;
    } else if (st->have_z) {
        st->z_age += 1;
    }
    /* --- mode manager --- */
    int64_t mode = st->mode;
    if (mode == VEH_BOOT) {
        if (usable) mode = VEH_STANDBY;
    } else if (st->faults_active) {
        if (mode != VEH_FAILSAFE) {
            st->failsafe_from_mission = mode == VEH_MISSION;
            mode = VEH_FAILSAFE;
        }
    } else if (mode == VEH_FAILSAFE) {
        if (st->wd_resume && st->armed && st->failsafe_from_mission && st->mission_clock) {
            mode = VEH_MISSION;
        } else {
            mode = VEH_STANDBY;
            st->mission_clock = 0;
        }
        st->failsafe_from_mission = 0;
    }
    st->mode = mode;
    /* --- outputs --- */
    VR y_crs = sens[VEH_S_PSIDOT_RPS];
    VR y_dep = st->zdot_mode == 1 ? zdot_diff : sens[VEH_S_ZDOT_FPS];
    VR y_spd = sens[VEH_S_U_FPS];
    if (st->mission_clock)
        st->mission_index = VNAME(reference_at)(st->seg, st->n_seg, st->mission_t, ref);
    st->adapting = 0;
    if (mode == VEH_MISSION) {
        if (usable) {
            /* error posture (eq. 4-9), guidance/path_follower.py::error_posture */
            VR x = sens[VEH_S_X_FT], y = sens[VEH_S_Y_FT], z = sens[VEH_S_Z_FT], psi = sens[VEH_S_PSI_RAD];
            VR rx = ref[0], ry = ref[1], rz = ref[2], rpsi = ref[3];
            VR cr, sr, c, s;
            VSINCOS(rpsi, &sr, &cr);
            VR dx = rx - st->r0 * cr - x;
            VR dy = ry - st->r0 * sr - y;
            VSINCOS(psi, &s, &c);
            err[0] = c * dx + s * dy;
            err[1] = -s * dx + c * dy;
            err[2] = VWRAP(rpsi - psi);
            err[3] = rz - z;
            /* Kanayama commands (eq. 4-8), path_follower.py::commands */
            VR u_ref = ref[4], r_ref = ref[5], zd_ref = ref[6];
            VR pe = err[2], spe, cpe;
            VSINCOS(pe, &spe, &cpe);
            VR u = u_ref * cpe + st->kx * err[0];
            VR r = r_ref + u_ref * (st->ky * err[1] + st->kpsi * spe);
            VR zd = zd_ref + st->kz * err[3];
            cmd[0] = VCLAMP(u, st->u_cmd_min, st->u_cmd_max);
            cmd[1] = VCLAMP(r, -st->r_cmd_max, st->r_cmd_max);
            cmd[2] = VCLAMP(zd, -st->zdot_cmd_max, st->zdot_cmd_max);
            int adapt = y_spd >= st->adp_min_speed;
            st->adapting = adapt;
            VR uc = VCH_STEP(crs, y_crs, cmd[1], adapt);
            VR ud = VCH_STEP(dep, y_dep, cmd[2], adapt);
            VR us = VCH_STEP(spd, y_spd, cmd[0], adapt) * st->spd_unit;   /* channel units -> RPM */
            if ((crs->faults | dep->faults | spd->faults) & DAC_FAULT_OUTPUT) {
                st->faults_active |= VEH_F_CHANNEL;
                st->faults_latched |= VEH_F_CHANNEL;
            }
            o[0] = uc;
            o[1] = -uc;
            o[2] = ud;
            o[3] = -ud;
            o[4] = us;
        }
        /* else: hold the last outputs until the watchdog decides */
    } else {
        VNAME(safe_outputs)(st);
        if (usable) {
            VNAME(track)(crs, y_crs, VC(0.0));
            VNAME(track)(dep, y_dep, VC(0.0));
            VNAME(track)(spd, y_spd, o[4] / st->spd_unit);
        }
    }
    /* final output guard: finite and within limits, whatever happened above */
    VR lim = st->surf_max;
    for (int i = 0; i < 4; i++) {
        VR v = o[i];
        if (!isfinite(v)) v = VC(0.0);
        st->act[i] = VCLAMP(v, -lim, lim);
    }
    VR v = o[4];
    if (!isfinite(v)) v = st->rpm_min;
    st->act[4] = VCLAMP(v, st->rpm_min, st->rpm_max);
    st->y_crs = y_crs;
    st->y_dep = y_dep;
    st->y_spd = y_spd;
    VNAME(telemetry)(st);
    if (st->mission_clock) {
        st->mission_ticks += 1;
        st->mission_t = (VR)st->mission_ticks * st->ts;
    }
    st->tick += 1;
}

#endif
