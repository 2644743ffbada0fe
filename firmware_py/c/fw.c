/* The standalone C firmware API (fw.h): image check and load, reset, step, commands.
 *
 * Step code: no allocation, clock or I/O; the image's CRC-32 is checked once, in fw_init.
 * fw_reset mirrors firmware_py/vehicle/control.py::reset and fw_command the ground-station-free subset of
 * firmware_py/vehicle/firmware.py::command, with the same refusals (tests/test_fw_image.py compares them).
 */
#include <string.h>

#include "fw.h"

/* CRC-32 (IEEE 802.3, reflected 0xEDB88320, init and final xor 0xFFFFFFFF: Python's zlib.crc32), bitwise:
 * run once at boot, no table in flash */
static uint32_t fw_crc32(const uint8_t *p, uint32_t n)
{
    uint32_t c = 0xFFFFFFFFu;
    for (uint32_t i = 0; i < n; i++) {
        c ^= p[i];
        for (int b = 0; b < 8; b++)
            c = (c >> 1) ^ (0xEDB88320u & (0u - (c & 1u)));
    }
    return c ^ 0xFFFFFFFFu;
}

#ifdef FW_FX32_DOUBLE_SHELL_ADAPTER
/* ---- TEMPORARY (slice W): the word interface of the fx32 build over the double shell vfxd_step, until slice
 * S's integer shell vfx_step (telemetry words + fractions in its state) replaces it. Exact both ways where the
 * double shell allows: a word's value is a double; a double becomes the nearest word (ties toward +inf). */
static const int8_t FW_SENS_F[VEH_N_SENS] = FW_SENSOR_FRAC;
static const int8_t FW_ACT_F[VEH_N_ACT] = FW_ACTUATOR_FRAC;

static double fw_adapter_to_double(int32_t q, int f)
{
    double x = (double)q;
    if (q == INT32_MIN)
        return x - x + (double)0 / 0.0;    /* NaN without libm */
    for (; f > 0; f--)
        x *= 0.5;                          /* exact */
    return x;
}

static int32_t fw_adapter_to_word(double x, int f)
{
    double v = x, t;
    int64_t i;
    if (x != x || x - x != 0)
        return INT32_MIN;
    for (; f > 0; f--)
        v *= 2.0;
    if (v >= 2147483647.0)
        return INT32_MAX;
    if (v <= -2147483647.0)
        return -INT32_MAX;
    t = v + 0.5;                           /* exact: |v| < 2^31 */
    i = (int64_t)t;
    if ((double)i > t)
        i--;                               /* floor */
    return (int32_t)i;
}

/* the telemetry fraction of each index: 0 for counts, enums, bit sets; the quantity's format otherwise */
static int8_t fw_adapter_tel_frac(int i)
{
    switch (i) {
    case VEH_T_TICK: case VEH_T_MODE: case VEH_T_ARMED: case VEH_T_FAULTS_ACTIVE: case VEH_T_FAULTS_LATCHED:
    case VEH_T_CRS_SAT: case VEH_T_DEP_SAT: case VEH_T_SPD_SAT: case VEH_T_ADAPTING: case VEH_T_INPUT_REJECTS:
    case VEH_T_STALE_TICKS: case VEH_T_WATCHDOG_TRIPS: case VEH_T_GP_BOUND_HITS: case VEH_T_SAT_FREEZES:
    case VEH_T_OVERFLOW_COUNT: case VEH_T_MISSION_INDEX: case VEH_T_REBUILD_PENDING: case VEH_T_PARAM_VERSION:
        return 0;
    case VEH_T_X_FT: case VEH_T_Y_FT: case VEH_T_REF_X_FT: case VEH_T_REF_Y_FT: case VEH_T_ERR_X_FT:
    case VEH_T_ERR_Y_FT: case VEH_T_RANGE_FT: case VEH_T_T_S: case VEH_T_MISSION_T_S:
        return 14;
    case VEH_T_Z_FT: case VEH_T_REF_Z_FT: case VEH_T_ERR_Z_FT: case VEH_T_ACT_SHAFT_RPM:
        return 20;
    case VEH_T_PSI_RAD: case VEH_T_REF_PSI_RAD: case VEH_T_ERR_PSI_RAD:
        return 28;
    case VEH_T_ACT_STERN_RUDDER_RAD: case VEH_T_ACT_BOW_RUDDER_RAD: case VEH_T_ACT_STERN_PLANES_RAD:
    case VEH_T_ACT_BOW_PLANES_RAD:
        return 30;
    case VEH_T_REF_R_RPS: case VEH_T_R_CMD_RPS:
        return 27;
    default:
        return 24;                         /* speeds, the channels' rows */
    }
}

static void fw_adapter_telemetry(fw_state *st)
{
    for (int i = 0; i < VEH_N_TELEM; i++) {
        st->tel_frac[i] = fw_adapter_tel_frac(i);
        st->tel_q[i] = fw_adapter_to_word(st->veh.telemetry[i], st->tel_frac[i]);
    }
}
#endif /* FW_FX32_DOUBLE_SHELL_ADAPTER */

int fw_init(fw_state *st, const fw_image *img)
{
    if (st == 0 || img == 0)
        return FW_E_NULL;
    st->ready = 0;
    fw_image_head h;
    memcpy(&h, img, sizeof h);              /* the fixed head; the data follows it */
    if (h.magic != FW_MAGIC)
        return FW_E_MAGIC;
    if (h.version != FW_IMAGE_VERSION)
        return FW_E_VERSION;
    if (h.size != FW_IMAGE_BYTES)
        return FW_E_SIZE;
    if (h.abi != HA_ABI_VERSION)
        return FW_E_ABI;
    if (h.build != FW_BUILD_ID)
        return FW_E_BUILD;
    if (fw_crc32((const uint8_t *)img + sizeof h, h.size - (uint32_t)sizeof h) != h.crc32)
        return FW_E_CRC;
    memset(st, 0, sizeof *st);
    fw_image_load(&st->veh, st->ch, img);
    st->img = img;
    st->ready = 1;
    fw_reset(st);
    return 0;
}

/* control.py::_safe_outputs: surfaces 0 rad, shaft ACT_RPM_MIN */
static void fw_safe_outputs(FW_VEH_STATE *v)
{
    FW_VREAL *o = (FW_VREAL *)v->out;
    o[0] = 0;
    o[1] = 0;
    o[2] = 0;
    o[3] = 0;
    o[4] = (FW_VREAL)v->rpm_min;
}

void fw_reset(fw_state *st)
{
    if (st == 0 || !st->ready)
        return;
    FW_VEH_STATE *v = &st->veh;
    for (int k = 0; k < FW_N_CH; k++) {
        FW_CH_RESET(&st->ch[k]);
#if defined(FW_BUILD_FX32)
        memset(st->ch[k].ovf, 0, sizeof(*st->ch[k].ovf) * CFX_NSIG);   /* OverflowCounters.reset */
        st->ch[k].ovf_total = 0;
#endif
    }
    fw_image_reset_scalars(v);        /* control._RESET_VALUES; ref, err, cmd zeroed */
    fw_safe_outputs(v);
    memset(v->telemetry, 0, sizeof(*v->telemetry) * VEH_N_TELEM);
    /* control.py::_telemetry(state) with act = None: the telemetry's actuator fields are `out` */
    const FW_VREAL *o = (const FW_VREAL *)v->out;
    for (int i = 0; i < VEH_N_ACT; i++)
        v->act[i] = o[i];
    FW_VEH_TELEMETRY(v);
#ifdef FW_FX32_DOUBLE_SHELL_ADAPTER
    fw_adapter_telemetry(st);
#endif
}

void fw_step(fw_state *st, const FW_REAL sensors[VEH_N_SENS], int fresh, FW_REAL actuators[VEH_N_ACT])
{
    if (st == 0 || !st->ready) {
        if (actuators != 0)
            for (int i = 0; i < VEH_N_ACT; i++)
                actuators[i] = 0;
        return;
    }
    FW_VEH_STATE *v = &st->veh;
    fresh = fresh && sensors != 0;
#ifdef FW_FX32_DOUBLE_SHELL_ADAPTER
    if (fresh)
        for (int i = 0; i < VEH_N_SENS; i++)
            v->sens_in[i] = fw_adapter_to_double(sensors[i], FW_SENS_F[i]);
    FW_VEH_STEP(v, fresh ? 1 : 0);
    fw_adapter_telemetry(st);
    if (actuators != 0)
        for (int i = 0; i < VEH_N_ACT; i++)
            actuators[i] = fw_adapter_to_word(v->act[i], FW_ACT_F[i]);
#else
    if (fresh)
        for (int i = 0; i < VEH_N_SENS; i++)
            v->sens_in[i] = sensors[i];
    FW_VEH_STEP(v, fresh ? 1 : 0);
    if (actuators != 0)
        for (int i = 0; i < VEH_N_ACT; i++)
            actuators[i] = v->act[i];
#endif
}

/* firmware.py::command: arm (STANDBY only, no active fault), disarm, mode MISSION / STANDBY, failsafe_test,
 * link_conflict, reset */
int fw_command(fw_state *st, int command, FW_REAL value)
{
    (void)value;
    if (st == 0 || !st->ready)
        return FW_R_NOT_READY;
    FW_VEH_STATE *v = &st->veh;
    switch (command) {
    case FW_CMD_ARM:
        if (v->mode != VEH_STANDBY)
            return FW_R_NOT_STANDBY;
        if (v->faults_active)
            return FW_R_FAULTS_ACTIVE;
        v->armed = 1;
        return 0;
    case FW_CMD_DISARM:
        v->armed = 0;
        if (v->mode == VEH_MISSION)
            v->mode = VEH_STANDBY;
        v->mission_clock = 0;
        v->failsafe_from_mission = 0;
        return 0;
    case FW_CMD_STANDBY:
        if (v->mode != VEH_MISSION && v->mode != VEH_STANDBY)
            return FW_R_BAD_MODE;
        v->mode = VEH_STANDBY;
        v->mission_clock = 0;
        return 0;
    case FW_CMD_MISSION:
        if (v->mode == VEH_MISSION)
            return 0;
        if (v->mode != VEH_STANDBY)
            return FW_R_NOT_STANDBY;
        if (!v->armed)
            return FW_R_NOT_ARMED;
        if (v->faults_active)
            return FW_R_FAULTS_ACTIVE;
        v->mode = VEH_MISSION;
        v->mission_t = 0;
        v->mission_ticks = 0;
        v->mission_clock = 1;
        v->mission_index = 0;
        return 0;
    case FW_CMD_FAILSAFE_TEST:
    case FW_CMD_LINK_CONFLICT: {
        int64_t bit = command == FW_CMD_FAILSAFE_TEST ? VEH_F_TEST : VEH_F_LINK_CONFLICT;
        v->faults_active |= bit;
        v->faults_latched |= bit;
        if (v->mode != VEH_FAILSAFE) {
            v->failsafe_from_mission = v->mode == VEH_MISSION;
            v->mode = VEH_FAILSAFE;
        }
        fw_safe_outputs(v);
        return 0;
    }
    case FW_CMD_RESET:
        fw_reset(st);
        return 0;
    default:
        return FW_R_UNKNOWN;
    }
}

#ifdef FW_FX32_DOUBLE_SHELL_ADAPTER
const FW_REAL *fw_telemetry(const fw_state *st)
{
    return st->tel_q;
}

const int8_t *fw_telemetry_frac(const fw_state *st)
{
    return st->tel_frac;
}
#else
const FW_REAL *fw_telemetry(const fw_state *st)
{
    return st->veh.telemetry;
}
#endif
