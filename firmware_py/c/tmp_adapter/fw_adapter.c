/* fw_adapter.c (TEMPORARY ADAPTER, slice E): fw.h over today's vehicle.c; see fw.h.  The commands mirror
 * firmware_py/vehicle/firmware.py::command (arm, disarm, mode MISSION / STANDBY, link_conflict). */
#include "fw.h"
#include "vehicle.h"

static void copy_words(uint64_t *dst, const uint64_t *src, uint32_t n)
{
    uint32_t i;
    for (i = 0; i < n; i++)
        dst[i] = src[i];
}

void fw_reset(fw_state *st)
{
    const fw_image *img = st->img;
    uint32_t i;
    for (i = 0; i < img->n_regions; i++)
        copy_words(img->ram[i], img->init[i], img->words[i]);
    for (i = 0; i < img->n_fixups; i++) {
        const fw_fixup *f = &img->fixups[i];
        char *at = (char *)img->ram[f->region] + f->offset;
        void *target = (char *)img->ram[f->target] + f->target_offset;
        *(void **)at = target;
    }
    st->veh = (veh_state *)img->ram[img->veh_region];
    for (i = 0; i < VEH_N_TELEM; i++)
        st->tel[i] = (FW_REAL)st->veh->telemetry[i];
}

int fw_init(fw_state *st, const fw_image *img)
{
    st->img = img;
    fw_reset(st);
    return st->veh->abi == HA_ABI_VERSION ? FW_E_OK : FW_E_ABI;
}

void fw_step(fw_state *st, const FW_REAL sensors[VEH_N_SENS], int fresh, FW_REAL actuators[VEH_N_ACT])
{
    veh_state *v = st->veh;
    int i;
    if (fresh)
        for (i = 0; i < VEH_N_SENS; i++)
            v->sens_in[i] = (double)sensors[i];
    FW_VEH_STEP(v, fresh ? 1 : 0);
    for (i = 0; i < VEH_N_ACT; i++)
        actuators[i] = (FW_REAL)v->act[i];
    for (i = 0; i < VEH_N_TELEM; i++)
        st->tel[i] = (FW_REAL)v->telemetry[i];
}

int fw_command(fw_state *st, int command, FW_REAL value)
{
    veh_state *v = st->veh;
    FW_VREAL *o = (FW_VREAL *)v->out;
    (void)value;
    switch (command) {
    case FW_CMD_ARM:
        if (v->mode != VEH_STANDBY || v->faults_active)
            return FW_REFUSED;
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
            return FW_REFUSED;
        v->mode = VEH_STANDBY;
        v->mission_clock = 0;
        return 0;
    case FW_CMD_MISSION:
        if (v->mode == VEH_MISSION)
            return 0;
        if (v->mode != VEH_STANDBY || !v->armed || v->faults_active)
            return FW_REFUSED;
        v->mode = VEH_MISSION;
        v->mission_t = 0.0;
        v->mission_ticks = 0;
        v->mission_clock = 1;
        v->mission_index = 0;
        return 0;
    case FW_CMD_LINK_CONFLICT:
        v->faults_active |= VEH_F_LINK_CONFLICT;
        v->faults_latched |= VEH_F_LINK_CONFLICT;
        if (v->mode != VEH_FAILSAFE) {
            v->failsafe_from_mission = v->mode == VEH_MISSION;
            v->mode = VEH_FAILSAFE;
        }
        o[0] = o[1] = o[2] = o[3] = (FW_VREAL)0;
        o[4] = (FW_VREAL)v->rpm_min;
        return 0;
    default:
        return FW_REFUSED;
    }
}

const FW_REAL *fw_telemetry(const fw_state *st)
{
    return st->tel;
}
