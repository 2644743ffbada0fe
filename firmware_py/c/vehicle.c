/* Vehicle firmware step in C (see vehicle.h): sensor check, watchdog, depth rate (eq. 4-10, 4-11), mode
 * manager, reference point, Kanayama path follower (eq. 4-8, 4-9), three DAC channel steps, output guard
 * and telemetry, operation by operation as firmware_py/vehicle/control.py::step.
 *
 * This file is a template instantiated three times (it includes itself with VEH_BODY defined), one per
 * channel build and array dtype: vf32f_step (cf32 channels, float arrays: the f32 vehicle image of c-f32),
 * vf32d_step (cf32, double: a c-f32 image built on float64 arrays, as the accuracy runs do), vfxd_step (cfx
 * channels, double: the c-fx32 image; overflow totals counted).
 * Build: gcc -O2 -std=c99 -ffp-contract=off (no fused multiply-add, as Python's float arithmetic). */
#ifndef VEH_BODY

#include <float.h>
#include <math.h>

#include "channel_f32.h"
#include "channel_fx.h"
#include "vehicle.h"

int64_t veh_sizeof(void) { return (int64_t)sizeof(veh_state); }

/* Python's float %: the remainder takes the divisor's sign (fmod, then add the divisor when the signs
 * differ); a zero remainder gets the divisor's sign. */
static double py_mod(double a, double w)
{
    double m = fmod(a, w);
    if (m != 0.0) {              /* NaN too: left as it is */
        if ((w < 0.0) != (m < 0.0))
            m += w;
    } else {
        m = copysign(0.0, w);
    }
    return m;
}

/* guidance/path_follower.py::wrap_pi: (a + pi) % 2 pi - pi */
double veh_wrap_pi(double a)
{
    const double pi = 3.141592653589793;
    return py_mod(a + pi, 2.0 * pi) - pi;
}

/* Exact product a*b = hi + lo by Veltkamp splitting (no FMA: -ffp-contract=off). */
static void two_prod(double a, double b, double *hi, double *lo)
{
    const double split = 134217729.0;            /* 2^27 + 1 */
    double ta = a * split, tb = b * split;
    double ah = ta - (ta - a), al = a - ah;
    double bh = tb - (tb - b), bl = b - bh;
    double p = ah * bh;
    double q = ah * bl + al * bh;
    double z = p + q;
    *hi = z;
    *lo = p - z + q + al * bl;
}

/* |a| >= |b|: a + b = s + e exactly */
static void fast_two_sum(double a, double b, double *s, double *e)
{
    double x = a + b;
    *s = x;
    *e = (a - x) + b;
}

/* math.hypot of CPython 3.10+ for two arguments: scale the larger magnitude into [0.5, 1) by a power of two,
 * sum the squares with error terms kept apart (1 + sum, so the running sum keeps its exponent), square
 * root, one Newton-style correction from the residual, scale back. inf wins over NaN. */
static double norm2(double ax, double ay, double mx)
{
    int e;
    double v[2] = {ax, ay};
    double csum = 1.0, f1 = 0.0, f2 = 0.0, hi, lo, s, t, h, x, scale;
    frexp(mx, &e);
    if (e < -1023) {                 /* subnormal: lift into normal range first */
        return DBL_MIN * norm2(ax / DBL_MIN, ay / DBL_MIN, mx / DBL_MIN);
    }
    scale = ldexp(1.0, -e);
    for (int i = 0; i < 2; i++) {
        x = v[i] * scale;
        two_prod(x, x, &hi, &lo);
        fast_two_sum(csum, hi, &s, &t);
        csum = s;
        f1 += lo;
        f2 += t;
    }
    h = sqrt(csum - 1.0 + (f1 + f2));
    two_prod(-h, h, &hi, &lo);
    fast_two_sum(csum, hi, &s, &t);
    csum = s;
    f1 += lo;
    f2 += t;
    x = csum - 1.0 + (f1 + f2);
    h += x / (2.0 * h);
    return h / scale;
}

double veh_py_hypot(double x, double y)
{
    double ax = fabs(x), ay = fabs(y), mx = 0.0;
    int nan = isnan(ax) || isnan(ay);
    if (ax > mx) mx = ax;
    if (ay > mx) mx = ay;
    if (isinf(mx)) return mx;
    if (nan) return NAN;
    if (mx == 0.0) return mx;
    return norm2(ax, ay, mx);
}

static double clampd(double v, double lo, double hi) { return v < lo ? lo : (v > hi ? hi : v); }

/* ---- the three instances: channel build x array dtype ---- */
#define VEH_BODY 1
#define VCH cf32_state
#define VCH_STEP cf32_step
#define VCH_OVF(c) 0                /* float targets: IEEE floats do not saturate */
#define VR float                    /* c-f32 on the f32 vehicle image (float32 arrays) */
#define VNAME(x) vf32f_##x
#include "vehicle.c"
#undef VR
#undef VNAME
#define VR double                   /* c-f32 channels on a float64 vehicle image */
#define VNAME(x) vf32d_##x
#include "vehicle.c"
#undef VR
#undef VNAME
#undef VCH
#undef VCH_STEP
#undef VCH_OVF
#define VCH cfx_state
#define VCH_STEP cfx_step
#define VCH_OVF(c) ((c)->ovf_total)
#define VR double                   /* c-fx32 (float64 vehicle image, as every fixed-point image) */
#define VNAME(x) vfxd_##x
#include "vehicle.c"

#else  /* ------------------------------------------------------------------------- template body */

/* firmware.py::_check_sensors: 0 if usable, else the fault bit (the first failing rule): static limits, then
 * the per-tick bounds against the last accepted frame (sens, accepted z_age + 1 ticks ago) */
static int64_t VNAME(check_sensors)(const veh_state *st, const double *s)
{
    int ok = 1;
    for (int i = 0; i < VEH_N_SENS; i++)
        ok &= fabs(s[i]) <= st->sns_lim[i];         /* NaN, inf fail: the limits are finite */
    double z = s[VEH_S_Z_FT];
    if (!(ok && st->sns_zmin <= z && z <= st->sns_zmax)) {
        for (int i = 0; i < VEH_N_SENS; i++)
            if (!isfinite(s[i]))
                return VEH_F_SENSOR_NONFINITE;
        double sp = st->sns_speed, ra = st->sns_rate;
        for (int i = 0; i < 3; i++)
            if (fabs(s[i]) > sp)
                return VEH_F_SENSOR_RANGE;
        if (fabs(s[VEH_S_P_RPS]) > ra || fabs(s[VEH_S_Q_RPS]) > ra || fabs(s[VEH_S_R_RPS]) > ra
            || fabs(s[VEH_S_PSIDOT_RPS]) > ra)
            return VEH_F_SENSOR_RANGE;
        if (fabs(s[VEH_S_X_FT]) > st->sns_pos || fabs(s[VEH_S_Y_FT]) > st->sns_pos)
            return VEH_F_SENSOR_RANGE;
        if (z < st->sns_zmin || z > st->sns_zmax)
            return VEH_F_SENSOR_RANGE;
        if (fabs(s[VEH_S_PHI_RAD]) > st->sns_tilt || fabs(s[VEH_S_THETA_RAD]) > st->sns_tilt)
            return VEH_F_SENSOR_RANGE;
        if (fabs(s[VEH_S_PSI_RAD]) > 1e4 || fabs(s[VEH_S_ZDOT_FPS]) > st->sns_zdot)
            return VEH_F_SENSOR_RANGE;
    }
    if (!st->have_z)
        return 0;                                   /* first frame since boot/reset: the new reference */
    double dt = st->ts * (double)(st->z_age + 1);
    if (fabs((z - st->z_prev) / dt) > st->sns_zdot) /* depth rate by difference (eq. 4-11) */
        return VEH_F_SENSOR_JUMP;
    const VR *r = (const VR *)st->sens;
    /* bound = rate * dt + tolerance, as firmware.py's sns_jrate * dt + sns_jtol element-wise */
    double lv = st->sns_acc * dt + st->sns_vel_tol, lw = st->sns_angacc * dt + st->sns_rate_tol;
    double lp = st->sns_speed * dt + st->sns_pos_tol, la = st->sns_rate * dt + st->sns_att_tol;
    ok = fabs(s[VEH_S_U_FPS] - (double)r[VEH_S_U_FPS]) <= lv;
    ok &= fabs(s[VEH_S_V_FPS] - (double)r[VEH_S_V_FPS]) <= lv;
    ok &= fabs(s[VEH_S_W_FPS] - (double)r[VEH_S_W_FPS]) <= lv;
    ok &= fabs(s[VEH_S_ZDOT_FPS] - (double)r[VEH_S_ZDOT_FPS]) <= lv;
    ok &= fabs(s[VEH_S_P_RPS] - (double)r[VEH_S_P_RPS]) <= lw;
    ok &= fabs(s[VEH_S_Q_RPS] - (double)r[VEH_S_Q_RPS]) <= lw;
    ok &= fabs(s[VEH_S_R_RPS] - (double)r[VEH_S_R_RPS]) <= lw;
    ok &= fabs(s[VEH_S_PSIDOT_RPS] - (double)r[VEH_S_PSIDOT_RPS]) <= lw;
    ok &= fabs(s[VEH_S_X_FT] - (double)r[VEH_S_X_FT]) <= lp;
    ok &= fabs(s[VEH_S_Y_FT] - (double)r[VEH_S_Y_FT]) <= lp;
    ok &= fabs(s[VEH_S_PHI_RAD] - (double)r[VEH_S_PHI_RAD]) <= la;
    ok &= fabs(s[VEH_S_THETA_RAD] - (double)r[VEH_S_THETA_RAD]) <= la;
    ok &= fabs(veh_wrap_pi(s[VEH_S_PSI_RAD] - (double)r[VEH_S_PSI_RAD])) <= la;   /* heading: the short way round */
    return ok ? 0 : VEH_F_SENSOR_JUMP;
}

/* guidance/reference.py::reference_at */
static int64_t VNAME(reference_at)(const VR *seg, int64_t n_seg, double t_s, VR *out)
{
    int64_t i = 0;
    while (i + 1 < n_seg && t_s >= (double)seg[(i + 1) * VEH_SEG_COLS])
        i++;
    const VR *row = seg + i * VEH_SEG_COLS;
    double t0 = row[0], x = row[1], y = row[2], z = row[3], psi = row[4], u = row[5], r = row[6], zd = row[7];
    double dt = t_s - t0;
    if (dt < 0.0) {                 /* before the mission's first time: wait at the start */
        dt = 0.0; u = 0.0; r = 0.0; zd = 0.0;
    }
    if (fabs(r) * dt > 1e-9) {
        double p1 = psi + r * dt;
        out[0] = (VR)(x + u / r * (sin(p1) - sin(psi)));
        out[1] = (VR)(y - u / r * (cos(p1) - cos(psi)));
        out[3] = (VR)p1;
    } else {
        out[0] = (VR)(x + u * dt * cos(psi));
        out[1] = (VR)(y + u * dt * sin(psi));
        out[3] = (VR)psi;
    }
    out[2] = (VR)(z + zd * dt);
    out[4] = (VR)u;
    out[5] = (VR)r;
    out[6] = (VR)zd;
    return i;
}

/* firmware.py::_track: filters follow the plant with frozen theta while the output is not applied */
static void VNAME(track)(VCH *c, double y, double u_applied)
{
    VCH_STEP(c, y, y, 0);
    c->u = u_applied;
    c->u_raw = u_applied;
    c->sat = 0;
}

static void VNAME(safe_outputs)(veh_state *st)
{
    VR *o = (VR *)st->out;
    o[0] = 0; o[1] = 0; o[2] = 0; o[3] = 0;
    o[4] = (VR)st->rpm_min;
}

/* firmware.py::_telemetry (with the actuator outputs of this step); exported for fw.c's reset */
void VNAME(telemetry)(veh_state *st)
{
    double *t = st->telemetry;
    const VR *s = (const VR *)st->sens, *r = (const VR *)st->ref, *e = (const VR *)st->err;
    const VR *cm = (const VR *)st->cmd;
    t[VEH_T_TICK] = (double)st->tick;
    t[VEH_T_T_S] = (double)st->tick * st->ts;
    t[VEH_T_MISSION_T_S] = st->mission_t;
    t[VEH_T_MODE] = (double)st->mode;
    t[VEH_T_ARMED] = st->armed ? 1.0 : 0.0;
    t[VEH_T_FAULTS_ACTIVE] = (double)st->faults_active;
    t[VEH_T_FAULTS_LATCHED] = (double)st->faults_latched;
    t[VEH_T_X_FT] = s[VEH_S_X_FT]; t[VEH_T_Y_FT] = s[VEH_S_Y_FT]; t[VEH_T_Z_FT] = s[VEH_S_Z_FT];
    t[VEH_T_PSI_RAD] = s[VEH_S_PSI_RAD]; t[VEH_T_U_FPS] = s[VEH_S_U_FPS];
    for (int k = 0; k < 7; k++) t[VEH_T_REF_X_FT + k] = r[k];       /* x y z psi u r zdot */
    t[VEH_T_REF_PSI_RAD] = veh_wrap_pi((double)r[3]);
    for (int k = 0; k < 4; k++) t[VEH_T_ERR_X_FT + k] = e[k];       /* x y psi z */
    t[VEH_T_RANGE_FT] = veh_py_hypot((double)r[0] - (double)s[VEH_S_X_FT], (double)r[1] - (double)s[VEH_S_Y_FT]);
    for (int k = 0; k < 3; k++) t[VEH_T_U_CMD_FPS + k] = cm[k];     /* u r zdot */
    VCH *chs[3] = {(VCH *)st->crs, (VCH *)st->dep, (VCH *)st->spd};
    double ys[3] = {st->y_crs, st->y_dep, st->y_spd};
    int64_t gp = 0, sf = 0, ovf = 0;
    for (int k = 0; k < 3; k++) {
        VCH *c = chs[k];
        double *tc = t + k * VEH_T_CH_STRIDE;       /* the crs_* names index every channel's block */
        tc[VEH_T_CRS_H1] = c->theta[0]; tc[VEH_T_CRS_K1] = c->theta[1]; tc[VEH_T_CRS_GP] = c->theta[2];
        tc[VEH_T_CRS_Y] = ys[k];
        tc[VEH_T_CRS_Y_MODEL] = c->y_model;
        tc[VEH_T_CRS_TRACK_ERR] = c->track_err;
        tc[VEH_T_CRS_U_RAW] = c->u_raw * (k == 2 ? st->spd_unit : 1.0);
        tc[VEH_T_CRS_SAT] = (double)c->sat;
        gp += c->gp_bound_hits;
        sf += c->sat_freezes;
        ovf += VCH_OVF(c);
    }
    for (int k = 0; k < VEH_N_ACT; k++) t[VEH_T_ACT_STERN_RUDDER_RAD + k] = st->act[k];
    t[VEH_T_ADAPTING] = st->adapting ? 1.0 : 0.0;
    t[VEH_T_INPUT_REJECTS] = (double)st->input_rejects;
    t[VEH_T_STALE_TICKS] = (double)st->stale_ticks;
    t[VEH_T_WATCHDOG_TRIPS] = (double)st->watchdog_trips;
    t[VEH_T_GP_BOUND_HITS] = (double)gp;
    t[VEH_T_SAT_FREEZES] = (double)sf;
    st->overflow_count = ovf;
    t[VEH_T_OVERFLOW_COUNT] = (double)ovf;
    int64_t cur = st->mission_kind == VEH_KIND_WAYPOINTS ? st->mission_index + 1 : st->mission_index;
    t[VEH_T_MISSION_INDEX] = (double)(cur < st->n_seg - 1 ? cur : st->n_seg - 1);
    t[VEH_T_REBUILD_PENDING] = st->rebuild_pending ? 1.0 : 0.0;
    t[VEH_T_PARAM_VERSION] = (double)st->param_version;
}

/* control.py::step (the parameter pick-up is done by the application layer before the call); the sensor
 * frame is st->sens_in (read only when fresh), the guarded actuator outputs go to st->act. */
void VNAME(step)(veh_state *st, int fresh)
{
    VR *sens = (VR *)st->sens, *ref = (VR *)st->ref, *err = (VR *)st->err, *cmd = (VR *)st->cmd;
    VR *o = (VR *)st->out;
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
        for (int i = 0; i < VEH_N_SENS; i++) sens[i] = (VR)st->sens_in[i];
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
    double zdot_diff = 0.0;
    if (usable) {
        double z = sens[VEH_S_Z_FT];
        st->z_age += 1;
        zdot_diff = st->have_z ? (z - st->z_prev) / (st->ts * (double)st->z_age) : (double)sens[VEH_S_ZDOT_FPS];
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
    double y_crs = sens[VEH_S_PSIDOT_RPS];
    double y_dep = st->zdot_mode == 1 ? zdot_diff : (double)sens[VEH_S_ZDOT_FPS];
    double y_spd = sens[VEH_S_U_FPS];
    if (st->mission_clock)
        st->mission_index = VNAME(reference_at)((const VR *)st->seg, st->n_seg, st->mission_t, ref);
    st->adapting = 0;
    if (mode == VEH_MISSION) {
        if (usable) {
            /* error posture (eq. 4-9), guidance/path_follower.py::error_posture */
            double x = sens[VEH_S_X_FT], y = sens[VEH_S_Y_FT], z = sens[VEH_S_Z_FT], psi = sens[VEH_S_PSI_RAD];
            double rx = ref[0], ry = ref[1], rz = ref[2], rpsi = ref[3];
            double cr = cos(rpsi), sr = sin(rpsi);
            double dx = rx - st->r0 * cr - x;
            double dy = ry - st->r0 * sr - y;
            double c = cos(psi), s = sin(psi);
            err[0] = (VR)(c * dx + s * dy);
            err[1] = (VR)(-s * dx + c * dy);
            err[2] = (VR)veh_wrap_pi(rpsi - psi);
            err[3] = (VR)(rz - z);
            /* Kanayama commands (eq. 4-8), path_follower.py::commands */
            double u_ref = ref[4], r_ref = ref[5], zd_ref = ref[6];
            double pe = err[2];
            double u = u_ref * cos(pe) + st->kx * (double)err[0];
            double r = r_ref + u_ref * (st->ky * (double)err[1] + st->kpsi * sin(pe));
            double zd = zd_ref + st->kz * (double)err[3];
            cmd[0] = (VR)clampd(u, st->u_cmd_min, st->u_cmd_max);
            cmd[1] = (VR)clampd(r, -st->r_cmd_max, st->r_cmd_max);
            cmd[2] = (VR)clampd(zd, -st->zdot_cmd_max, st->zdot_cmd_max);
            int adapt = y_spd >= st->adp_min_speed;
            st->adapting = adapt;
            double uc = VCH_STEP(crs, y_crs, (double)cmd[1], adapt);
            double ud = VCH_STEP(dep, y_dep, (double)cmd[2], adapt);
            double us = VCH_STEP(spd, y_spd, (double)cmd[0], adapt) * st->spd_unit;   /* channel units -> RPM */
            if ((crs->faults | dep->faults | spd->faults) & DAC_FAULT_OUTPUT) {
                st->faults_active |= VEH_F_CHANNEL;
                st->faults_latched |= VEH_F_CHANNEL;
            }
            o[0] = (VR)uc;
            o[1] = (VR)(-uc);
            o[2] = (VR)ud;
            o[3] = (VR)(-ud);
            o[4] = (VR)us;
        }
        /* else: hold the last outputs until the watchdog decides */
    } else {
        VNAME(safe_outputs)(st);
        if (usable) {
            VNAME(track)(crs, y_crs, 0.0);
            VNAME(track)(dep, y_dep, 0.0);
            VNAME(track)(spd, y_spd, (double)o[4] / st->spd_unit);
        }
    }
    /* final output guard: finite and within limits, whatever happened above */
    double lim = st->surf_max;
    for (int i = 0; i < 4; i++) {
        double v = o[i];
        if (!isfinite(v)) v = 0.0;
        st->act[i] = clampd(v, -lim, lim);
    }
    double v = o[4];
    if (!isfinite(v)) v = st->rpm_min;
    st->act[4] = clampd(v, st->rpm_min, st->rpm_max);
    st->y_crs = y_crs;
    st->y_dep = y_dep;
    st->y_spd = y_spd;
    VNAME(telemetry)(st);
    if (st->mission_clock) {
        st->mission_ticks += 1;
        st->mission_t = (double)st->mission_ticks * st->ts;
    }
    st->tick += 1;
}

#endif
