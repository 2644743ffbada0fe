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

#if defined(FW_BUILD_FX32)
/* the telemetry fractions as the API's int8 (the shell's state holds them as int32 words) */
static void fw_tel_frac(fw_state *st)
{
    for (int i = 0; i < VEH_N_TELEM; i++)
        st->tel_frac[i] = (int8_t)st->veh.tel_frac[i];
}
#endif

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
#if defined(FW_BUILD_FX32)
    vfx_safe_outputs(v);
#else
    FW_VREAL *o = (FW_VREAL *)v->out;
    o[0] = 0;
    o[1] = 0;
    o[2] = 0;
    o[3] = 0;
    o[4] = (FW_VREAL)v->rpm_min;
#endif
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
#if defined(FW_BUILD_FX32)
    vfx_reset(v);                     /* control_fx.reset_q: the word state, safe outputs, telemetry */
    fw_tel_frac(st);
#else
    fw_safe_outputs(v);
    memset(v->telemetry, 0, sizeof(*v->telemetry) * VEH_N_TELEM);
    /* control.py::_telemetry(state) with act = None: the telemetry's actuator fields are `out` */
    const FW_VREAL *o = (const FW_VREAL *)v->out;
    for (int i = 0; i < VEH_N_ACT; i++)
        v->act[i] = o[i];
    FW_VEH_TELEMETRY(v);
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
#if defined(FW_BUILD_FX32)
    /* the integer shell: words in, words out (SENSOR_FRAC / ACTUATOR_FRAC) */
    vfx_step(v, fresh ? sensors : v->sens_q, fresh ? 1 : 0, v->act_q);
    fw_tel_frac(st);
    if (actuators != 0)
        for (int i = 0; i < VEH_N_ACT; i++)
            actuators[i] = v->act_q[i];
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
#if !defined(FW_BUILD_FX32)
        v->mission_t = 0;             /* (the integer shell's mission time is mission_ticks Ts) */
#endif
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

#if defined(FW_BUILD_FX32)
const FW_REAL *fw_telemetry(const fw_state *st)
{
    return st->veh.telemetry_q;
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
