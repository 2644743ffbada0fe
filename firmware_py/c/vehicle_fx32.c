/* The integer-only vehicle shell of the fx32 build (vehicle.h): firmware_py/vehicle/control_fx.py::step_q in C,
 * operation by operation, bit for bit.
 *
 * Sensor check (static limits, depth window, per-tick jump bounds against the last accepted frame, depth rate
 * by difference eq. 4-11), watchdog, mode manager, reference point, error posture and Kanayama commands (eq.
 * 4-8, 4-9: guidance_fx.c), the three c-fx32 channels through their word interface (cfx_step_q), bow = -stern,
 * output guard and telemetry words with their fractions.  Every value an int32 word of a static fraction
 * (FX_F_*, layout.h from firmware_py/vehicle/fx_formats.py), every operation one of fw_fx.h: int32 words, int64
 * products and accumulators, one rounding each (nearest, ties toward +inf), saturation; the one 64-bit division
 * is fx_div (__aeabi_ldivmod on a Cortex-M3).  No float or double anywhere: sensors in and actuators out are
 * words (SENSOR_FRAC / ACTUATOR_FRAC); the host converts (Python).  Time: t = ticks Ts from the int64 Ts in Q40
 * (ts_q40), one rounding: no drift.  vfx_step allocates nothing and does no I/O.
 * Build: gcc -O2 -std=c99; cross: arm-none-eabi-gcc -mcpu=cortex-m3 -mthumb -mfloat-abi=soft. */
#include <stdint.h>

#include "channel_fx.h"
#include "fw_fx.h"
#include "guidance_fx.h"
#include "vehicle.h"

#define ZD_SHIFT 40           /* the depth-rate numerator's largest left shift (control_fx._ZD_SHIFT) */
#define AGE_MAX (INT64_C(1) << 22)    /* n Ts_Q40 < 2^63: ticks since the last accepted frame, capped */

static const int32_t tel_frac_static[VEH_N_TELEM] = VFX_TEL_FRAC_INIT;

int64_t veh_sizeof_fx(void) { return (int64_t)sizeof(veh_state_fx); }

static inline int64_t iabs64(int64_t v) { return v < 0 ? -v : v; }

static inline int bitlen64(uint64_t v) { return v ? 64 - __builtin_clzll(v) : 0; }

/* ticks Ts as an F_TIME_S word: one rounding of the exact int64 product (control_fx.time_q) */
static int32_t time_q(const veh_state_fx *st, int64_t ticks)
{
    return fx_sat(fx_rshr(ticks * st->ts_q40, FX_F_TS_HI - FX_F_TIME_S));
}

/* n Ts (s) in F_DT_S, saturated */
static int32_t dt_q(const veh_state_fx *st, int64_t n)
{
    return fx_sat(fx_rshr(n * st->ts_q40, FX_F_TS_HI - FX_F_DT_S));
}

/* depth rate by difference (eq. 4-11): dz / (n Ts), dz an int64 difference of F_DEPTH_FT words; F_SPEED_FPS */
static int32_t zdot_q(const veh_state_fx *st, int64_t dz, int64_t n)
{
    int s = ZD_SHIFT;
    const int b = bitlen64((uint64_t)iabs64(dz));
    if (b > 59 - s) s = 59 - b;
    const int64_t den = fx_rshr(n * st->ts_q40, FX_F_TS_HI - (s + FX_F_DEPTH_FT - FX_F_SPEED_FPS));
    return fx_sat(fx_div(dz * ((int64_t)1 << s), den));
}

static int64_t age(const veh_state_fx *st)
{
    const int64_t n = st->z_age + 1;
    return n < AGE_MAX ? n : AGE_MAX;
}

/* 0 if the word frame is usable, else the fault bit (control_fx._check_sensors_q) */
static int64_t check_sensors(const veh_state_fx *st, const int32_t *s)
{
    const int32_t z = s[VEH_S_Z_FT];
    int ok = st->sns_zmin_q <= z && z <= st->sns_zmax_q;
    for (int i = 0; i < VEH_N_SENS; i++)
        if (iabs64(s[i]) > st->sns_lim_q[i])       /* FX_NAN (|.| = 2^31) fails every limit */
            ok = 0;
    if (!ok) {
        for (int i = 0; i < VEH_N_SENS; i++)
            if (s[i] == FX_NAN)
                return VEH_F_SENSOR_NONFINITE;
        return VEH_F_SENSOR_RANGE;
    }
    if (!st->have_z)
        return 0;                                   /* first frame since boot/reset: the new reference */
    const int64_t n = age(st);
    if (iabs64(zdot_q(st, (int64_t)z - st->z_prev_q, n)) > st->sns_zdot_q)
        return VEH_F_SENSOR_JUMP;
    const int64_t dt = dt_q(st, n);
    const int32_t *r = st->sens_q;
    for (int i = 0; i < VEH_N_SENS; i++) {
        if (i == VEH_S_Z_FT) continue;              /* depth: its difference rate above */
        int64_t d = (int64_t)s[i] - r[i];
        if (i == VEH_S_PSI_RAD) d = gfx_wrap_pi(d); /* heading: the short way round */
        if (iabs64(d) > fx_rshr((int64_t)st->sns_jrate_q[i] * dt, FX_F_DT_S) + st->sns_jtol_q[i])
            return VEH_F_SENSOR_JUMP;
    }
    return 0;
}

static void safe_outputs(veh_state_fx *st)
{
    int32_t *o = st->out_q;
    o[0] = 0; o[1] = 0; o[2] = 0; o[3] = 0;
    o[4] = st->rpm_min_q;
}

void vfx_safe_outputs(veh_state_fx *st) { safe_outputs(st); }

/* the channel follows the plant with frozen theta while its output is not applied (bumpless transfer) */
static void track(cfx_state *c, int32_t y, int f_y, int32_t u, int f_u)
{
    (void)cfx_step_q(c, y, f_y, y, f_y, 0, f_u);
    cfx_set_u_q(c, u, f_u);
}

/* control_fx._telemetry_q with the actuator words act */
static void telemetry(veh_state_fx *st, const int32_t *act)
{
    int32_t *t = st->telemetry_q, *tf = st->tel_frac;
    const int32_t *s = st->sens_q, *r = st->ref_q;
    for (int i = 0; i < VEH_N_TELEM; i++) tf[i] = tel_frac_static[i];
    t[VEH_T_TICK] = fx_sat(st->tick);
    t[VEH_T_T_S] = time_q(st, st->tick);
    t[VEH_T_MISSION_T_S] = time_q(st, st->mission_ticks);
    t[VEH_T_MODE] = (int32_t)st->mode;
    t[VEH_T_ARMED] = st->armed ? 1 : 0;
    t[VEH_T_FAULTS_ACTIVE] = (int32_t)st->faults_active;
    t[VEH_T_FAULTS_LATCHED] = (int32_t)st->faults_latched;
    t[VEH_T_X_FT] = s[VEH_S_X_FT]; t[VEH_T_Y_FT] = s[VEH_S_Y_FT]; t[VEH_T_Z_FT] = s[VEH_S_Z_FT];
    t[VEH_T_PSI_RAD] = s[VEH_S_PSI_RAD]; t[VEH_T_U_FPS] = s[VEH_S_U_FPS];
    for (int k = 0; k < 7; k++) t[VEH_T_REF_X_FT + k] = r[k];       /* x y z psi u r zdot */
    t[VEH_T_REF_PSI_RAD] = gfx_wrap_pi(r[3]);
    for (int k = 0; k < 4; k++) t[VEH_T_ERR_X_FT + k] = st->err_q[k];
    t[VEH_T_RANGE_FT] = gfx_hypot(fx_sat((int64_t)r[0] - s[VEH_S_X_FT]), fx_sat((int64_t)r[1] - s[VEH_S_Y_FT]));
    for (int k = 0; k < 3; k++) t[VEH_T_U_CMD_FPS + k] = st->cmd_q[k];
    cfx_state *chs[3] = {(cfx_state *)st->crs, (cfx_state *)st->dep, (cfx_state *)st->spd};
    const int32_t ys[3] = {st->y_crs_q, st->y_dep_q, st->y_spd_q};
    int64_t gp = 0, sf = 0, ovf = 0;
    for (int k = 0; k < 3; k++) {
        const cfx_state *c = chs[k];
        const int32_t *th = c->W + c->off[CFX_THETA], *thf = c->W + c->off[CFX_FTH];
        int32_t *tc = t + k * VEH_T_CH_STRIDE, *fc = tf + k * VEH_T_CH_STRIDE;
        for (int j = 0; j < 3; j++) {
            tc[VEH_T_CRS_H1 + j] = th[j];
            fc[VEH_T_CRS_H1 + j] = thf[j];
        }
        tc[VEH_T_CRS_Y] = ys[k];
        tc[VEH_T_CRS_Y_MODEL] = c->y_model_q;
        fc[VEH_T_CRS_Y_MODEL] = c->f_ym;
        tc[VEH_T_CRS_TRACK_ERR] = c->track_err_q;
        fc[VEH_T_CRS_TRACK_ERR] = c->f_ym;
        /* u_raw in the channel's u format -> surface rad; surge: times SPD_U_UNIT, RPM */
        tc[VEH_T_CRS_U_RAW] = k == 2 ? fx_mul(c->u_raw_q, st->spd_unit_q, c->f_u)
                                     : fx_rescale(c->u_raw_q, c->f_u, FX_F_SURFACE_RAD);
        tc[VEH_T_CRS_SAT] = c->sat;
        gp += c->gp_bound_hits;
        sf += c->sat_freezes;
        ovf += c->ovf_total;
    }
    for (int k = 0; k < VEH_N_ACT; k++) t[VEH_T_ACT_STERN_RUDDER_RAD + k] = act[k];
    t[VEH_T_ADAPTING] = st->adapting ? 1 : 0;
    t[VEH_T_INPUT_REJECTS] = fx_sat(st->input_rejects);
    t[VEH_T_STALE_TICKS] = fx_sat(st->stale_ticks);
    t[VEH_T_WATCHDOG_TRIPS] = fx_sat(st->watchdog_trips);
    t[VEH_T_GP_BOUND_HITS] = fx_sat(gp);
    t[VEH_T_SAT_FREEZES] = fx_sat(sf);
    st->overflow_count = ovf;
    t[VEH_T_OVERFLOW_COUNT] = fx_sat(ovf);
    const int64_t cur = st->mission_kind == VEH_KIND_WAYPOINTS ? st->mission_index + 1 : st->mission_index;
    t[VEH_T_MISSION_INDEX] = (int32_t)(cur < st->n_seg - 1 ? cur : st->n_seg - 1);
    t[VEH_T_REBUILD_PENDING] = st->rebuild_pending ? 1 : 0;
    t[VEH_T_PARAM_VERSION] = fx_sat(st->param_version);
}

void vfx_telemetry(veh_state_fx *st) { telemetry(st, st->out_q); }

/* control_fx.reset_q: the word state after the scalar reset (the caller resets the channels and the scalars) */
void vfx_reset(veh_state_fx *st)
{
    st->z_prev_q = st->y_crs_q = st->y_dep_q = st->y_spd_q = 0;
    for (int i = 0; i < 7; i++) st->ref_q[i] = 0;
    for (int i = 0; i < 4; i++) st->err_q[i] = 0;
    for (int i = 0; i < 3; i++) st->cmd_q[i] = 0;
    for (int i = 0; i < VEH_N_SENS; i++) st->sens_q[i] = 0;
    for (int i = 0; i < VEH_N_ACT; i++) st->act_q[i] = 0;
    for (int i = 0; i < VEH_N_TELEM; i++) st->telemetry_q[i] = 0;
    safe_outputs(st);
    telemetry(st, st->out_q);
}

void vfx_step(veh_state_fx *st, const int32_t sens_q[VEH_N_SENS], int fresh, int32_t act_q[VEH_N_ACT])
{
    int32_t *s = st->sens_q, *ref = st->ref_q, *o = st->out_q;
    cfx_state *crs = (cfx_state *)st->crs, *dep = (cfx_state *)st->dep, *spd = (cfx_state *)st->spd;
    /* --- sensor check and watchdog --- */
    int usable = 0;
    if (fresh) {
        const int64_t bad = check_sensors(st, sens_q);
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
        for (int i = 0; i < VEH_N_SENS; i++) s[i] = sens_q[i];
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
    int32_t zdot_diff = 0;
    if (usable) {
        const int32_t z = s[VEH_S_Z_FT];
        zdot_diff = st->have_z ? zdot_q(st, (int64_t)z - st->z_prev_q, age(st)) : s[VEH_S_ZDOT_FPS];
        st->have_z = 1;
        st->z_prev_q = z;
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
    const int32_t y_crs = s[VEH_S_PSIDOT_RPS];
    const int32_t y_dep = st->zdot_mode == 1 ? zdot_diff : s[VEH_S_ZDOT_FPS];
    const int32_t y_spd = s[VEH_S_U_FPS];
    if (st->mission_clock)
        st->mission_index = gfx_reference_at(st->seg_q, (int)st->n_seg, time_q(st, st->mission_ticks), ref);
    st->adapting = 0;
    if (mode == VEH_MISSION) {
        if (usable) {
            int32_t *err = st->err_q, *cmd = st->cmd_q;
            gfx_error_posture(s[VEH_S_X_FT], s[VEH_S_Y_FT], s[VEH_S_Z_FT], s[VEH_S_PSI_RAD], ref[0], ref[1], ref[2],
                              ref[3], st->r0_q, err);
            gfx_commands(err, ref[4], ref[5], ref[6], st->kx_q, st->ky_q, st->kpsi_q, st->kz_q, st->u_cmd_min_q,
                         st->u_cmd_max_q, st->r_cmd_max_q, st->zdot_cmd_max_q, cmd);
            const int adapt = y_spd >= st->adp_min_speed_q;
            st->adapting = adapt;
            const int32_t uc = cfx_step_q(crs, y_crs, FX_F_RATE_RPS, cmd[1], FX_F_RATE_RPS, adapt, FX_F_SURFACE_RAD);
            const int32_t ud = cfx_step_q(dep, y_dep, FX_F_SPEED_FPS, cmd[2], FX_F_SPEED_FPS, adapt,
                                          FX_F_SURFACE_RAD);
            int32_t us = cfx_step_q(spd, y_spd, FX_F_SPEED_FPS, cmd[0], FX_F_SPEED_FPS, adapt, FX_F_SURGE_U);
            us = fx_mul(us, st->spd_unit_q, FX_F_SURGE_U);                 /* channel units -> RPM */
            if ((crs->faults | dep->faults | spd->faults) & DAC_FAULT_OUTPUT) {
                st->faults_active |= VEH_F_CHANNEL;
                st->faults_latched |= VEH_F_CHANNEL;
            }
            o[0] = uc;
            o[1] = -uc;                 /* symmetric saturation: the negation of a word is a word */
            o[2] = ud;
            o[3] = -ud;
            o[4] = us;
        }
        /* else: hold the last outputs until the watchdog decides */
    } else {
        safe_outputs(st);
        if (usable) {
            track(crs, y_crs, FX_F_RATE_RPS, 0, FX_F_SURFACE_RAD);
            track(dep, y_dep, FX_F_SPEED_FPS, 0, FX_F_SURFACE_RAD);
            /* the applied shaft speed in channel units: RPM / SPD_U_UNIT (int64 division, nearest) */
            const int32_t u_ch = st->spd_unit_q > 0
                ? fx_sat(fx_div((int64_t)o[4] * ((int64_t)1 << FX_F_SURGE_U), st->spd_unit_q)) : 0;
            track(spd, y_spd, FX_F_SPEED_FPS, u_ch, FX_F_SURGE_U);
        }
    }
    /* final output guard: within limits, whatever happened above (FX_NAN: the safe value) */
    const int32_t lim = st->surf_max_q;
    for (int i = 0; i < 4; i++) {
        int32_t v = o[i];
        if (v == FX_NAN) v = 0;
        act_q[i] = v < -lim ? -lim : (v > lim ? lim : v);
    }
    int32_t v = o[4];
    if (v == FX_NAN) v = st->rpm_min_q;
    act_q[4] = v < st->rpm_min_q ? st->rpm_min_q : (v > st->rpm_max_q ? st->rpm_max_q : v);
    st->y_crs_q = y_crs;
    st->y_dep_q = y_dep;
    st->y_spd_q = y_spd;
    telemetry(st, act_q);
    if (st->mission_clock)
        st->mission_ticks += 1;
    st->tick += 1;
}
