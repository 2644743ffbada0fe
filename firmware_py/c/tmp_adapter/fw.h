/* fw.h (TEMPORARY ADAPTER, slice E): the standalone firmware API of interfaces.md over today's vehicle.c, until
 * slice D's fw.h / fw_image.c land (then this directory goes).  The image is a snapshot of the C state the
 * Python loader built (firmware_py/targets/c_snapshot.py writes fw_image.h / fw_image.c into the build dir):
 * fw_init copies its regions into RAM and fixes the pointers; fw_step is vehicle.c's step. */
#ifndef HOPFIELD_AUV_FW_H
#define HOPFIELD_AUV_FW_H

#include <stdint.h>
#include "fw_image.h"   /* FW_BUILD_F32 or FW_BUILD_FX32, FW_REAL, FW_VREAL, FW_VEH_STEP, region counts */
#include "layout.h"

enum { FW_CMD_ARM = 1, FW_CMD_DISARM = 2, FW_CMD_MISSION = 3, FW_CMD_STANDBY = 4, FW_CMD_LINK_CONFLICT = 5 };
enum { FW_E_OK = 0, FW_E_ABI = 1 };
enum { FW_REFUSED = 1 };

typedef struct { uint32_t region, offset, target, target_offset; } fw_fixup;
typedef struct {
    uint32_t n_regions, n_fixups, veh_region;
    const uint64_t *const *init;     /* initial words of each region */
    uint64_t *const *ram;            /* its RAM copy */
    const uint32_t *words;           /* its size in 8-byte words */
    const fw_fixup *fixups;          /* pointer fields to rebase onto the RAM copies */
} fw_image;

typedef struct {
    const fw_image *img;
    veh_state *veh;
    FW_REAL tel[VEH_N_TELEM];
} fw_state;

int  fw_init(fw_state *st, const fw_image *img);
void fw_reset(fw_state *st);
void fw_step(fw_state *st, const FW_REAL sensors[VEH_N_SENS], int fresh, FW_REAL actuators[VEH_N_ACT]);
int  fw_command(fw_state *st, int command, FW_REAL value);
const FW_REAL *fw_telemetry(const fw_state *st);
extern const fw_image FW_IMAGE;

#endif
