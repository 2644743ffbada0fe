/* The standalone C firmware: the whole vehicle (the shell and three DAC channels) from one const image.
 *
 * A board compiles fw.c, the build's step code and the generated fw_image.c with -DFW_BUILD_F32 or
 * -DFW_BUILD_FX32 (the image's build; without one, the core's: below), allocates one `static fw_state` (fixed-size members only: no malloc
 * anywhere) and calls
 *     fw_init(&st, &FW_IMAGE);                      once: checks the image, binds it, fw_reset
 *     fw_command(&st, FW_CMD_ARM, 0); ...           between steps
 *     fw_step(&st, sensors, fresh, actuators);      every tick
 * This header and fw.c need no generated image: the build define selects the types, layout.h (committed,
 * generated from the Python tables) gives the indices and the enums FW_CMD_*, FW_R_*, FW_E_*, FW_P_*, and the
 * per-run image (fw_image.c, firmware_py/design/fw_image.py, `hopfield-auv image ... --firmware DIR`) defines
 * FW_IMAGE, its loader and the RAM storage of its arrays.
 *
 * The builds' interfaces:
 *   FW_BUILD_F32   sensors, actuators, telemetry: float (FW_REAL), the whole step in single precision;
 *   FW_BUILD_FX32  int32 words (FW_REAL = int32_t): sensors_q[i] of fraction FW_SENSOR_FRAC[i], actuators_q[i]
 *                  of FW_ACTUATOR_FRAC[i] (firmware_py/vehicle/fx_formats.py), telemetry words of
 *                  fraction fw_telemetry_frac()[i] (0 for counts and enums); FX_NAN (INT32_MIN) marks a
 *                  non-finite sensor. Integer arithmetic only.
 * Python (ctypes) is only the host test harness of this code.
 */
#ifndef HOPFIELD_AUV_FW_H
#define HOPFIELD_AUV_FW_H

#include <stdint.h>

#include "layout.h"     /* VEH_*, FW_CMD_*, FW_R_*, FW_E_*, FW_P_*, FW_MAGIC, FW_IMAGE_VERSION, word formats */
#include "vehicle.h"    /* the vehicle step of the build */
#include "channel_f32.h"
#include "channel_fx.h"

/* No build define: the build that fits the core being compiled for, so every file compiles on its own: a core with
 * a single-precision FPU (__ARM_FP bit 2: Cortex-M4F/M7) or a host gets FW_BUILD_F32, an ARM core without one
 * (Cortex-M0/M3) FW_BUILD_FX32. The bench always passes the image's define (hil_bridge/pil/build.py). */
#if !defined(FW_BUILD_F32) && !defined(FW_BUILD_FX32)
#if defined(__arm__) && !(defined(__ARM_FP) && (__ARM_FP & 4))
#define FW_BUILD_FX32 1
#else
#define FW_BUILD_F32 1
#endif
#endif

#if defined(FW_BUILD_F32) && defined(FW_BUILD_FX32)
#error "fw.h: define one build, FW_BUILD_F32 or FW_BUILD_FX32, not both"
#elif defined(FW_BUILD_F32)
typedef float FW_REAL;               /* sensors, actuators, telemetry, command value */
#define FW_VREAL float               /* the vehicle struct's arrays */
#define FW_VEH_STATE veh_state_f32
#define FW_CH_STATE cf32_state
#define FW_CH_RESET cf32_reset
#define FW_VEH_STEP vf32f_step
#define FW_VEH_TELEMETRY vf32f_telemetry
#define FW_BUILD_ID FW_BUILD_ID_F32
#elif defined(FW_BUILD_FX32)
typedef int32_t FW_REAL;             /* int32 words (formats above) */
#define FW_VEH_STATE veh_state_fx      /* the integer shell (vehicle_fx32.c) */
#define FW_CH_STATE cfx_state
#define FW_CH_RESET cfx_reset
#define FW_VEH_STEP vfx_step
#define FW_VEH_TELEMETRY vfx_telemetry
#define FW_BUILD_ID FW_BUILD_ID_FX32
#endif

#define FW_N_CH 3                    /* course, depth, surge */

/* The image: a fixed 24-byte head (fw_image_head, all uint32) then the generated data the CRC-32 covers
 * (struct fw_image is defined by the image's generated fw_image.h; fw.c reads only the head and the bytes). */
typedef struct {
    uint32_t magic, version, size, crc32, abi, build;   /* size: bytes of the whole image, head included */
} fw_image_head;
typedef struct fw_image fw_image;

typedef struct {
    FW_VEH_STATE veh;            /* the shell's state; its pointers go into ch and the image's RAM storage */
    FW_CH_STATE ch[FW_N_CH];     /* course, depth, surge */
    const fw_image *img;         /* the image fw_init accepted (its const arrays stay in flash) */
    int32_t ready;               /* 1 after a successful fw_init */
#if defined(FW_BUILD_FX32)
    int8_t tel_frac[VEH_N_TELEM];  /* the telemetry words' fractions (fw_telemetry_frac), from veh.tel_frac */
#endif
} fw_state;

/* check the image (magic, version, size, layout ABI, build, CRC-32) and load it into st, then fw_reset;
 * 0 = ok, else FW_E_* (st is then not ready: fw_step outputs zeros, fw_command refuses) */
int  fw_init(fw_state *st, const fw_image *img);
/* firmware reset (control.py::reset): channels to theta0, mode BOOT, disarmed, faults and counters cleared */
void fw_reset(fw_state *st);
/* one vehicle step (control.py::step): sensors read when fresh, guarded actuator outputs written */
void fw_step(fw_state *st, const FW_REAL sensors[VEH_N_SENS], int fresh, FW_REAL actuators[VEH_N_ACT]);
/* an operator command between steps (firmware.py::command): 0 accepted, else FW_R_*; value unused so far */
int  fw_command(fw_state *st, int command, FW_REAL value);
/* the telemetry vector of the last step, VEH_T_* indexed (FX32: words) */
const FW_REAL *fw_telemetry(const fw_state *st);
#ifdef FW_BUILD_FX32
/* the fraction bits of each telemetry word, VEH_T_* indexed (0: a count, an enum or a bit set) */
const int8_t *fw_telemetry_frac(const fw_state *st);
#endif

/* ---- defined by the generated fw_image.c of one image ---- */
extern const fw_image FW_IMAGE;
/* sizeof(fw_image) the loader was generated for (fw_init refuses an image of another size: FW_E_SIZE) */
extern const uint32_t FW_IMAGE_BYTES;
/* the image's scalars into the state, its RAM arrays into the storage of fw_image.c, every pointer bound */
void fw_image_load(FW_VEH_STATE *veh, FW_CH_STATE *ch, const fw_image *img);
/* control._RESET_VALUES; ref, err, cmd zeroed */
void fw_image_reset_scalars(FW_VEH_STATE *veh);

#endif
