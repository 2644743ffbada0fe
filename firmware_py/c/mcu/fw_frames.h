/* fw_frames.h: the recorded frames mcu/fw_replay.c replays, defined by a generated fw_frames.c
 * (hil_bridge/pil/replay.py: frames_source) linked in; this declaration is committed, so fw_replay.c compiles
 * without a recorded run. FW_REAL is the build's (fw.h): float, or the FX32 build's int32 sensor words. */
#ifndef HOPFIELD_AUV_FW_FRAMES_H
#define HOPFIELD_AUV_FW_FRAMES_H

#include <stdint.h>

#include "../fw.h"

#define FW_REPLAY_MAX_CMDS 32           /* commands a replay may give (the generator refuses more) */

extern const int32_t FW_REPLAY_N_TICKS;
extern const int32_t FW_REPLAY_N_CMDS;
extern const FW_REAL FW_REPLAY_FRAMES[][VEH_N_SENS];    /* FW_REPLAY_N_TICKS rows */
extern const uint8_t FW_REPLAY_FRESH[];                 /* FW_REPLAY_N_TICKS */
extern const int32_t FW_REPLAY_CMD_TICK[];              /* FW_REPLAY_N_CMDS (at least one element) */
extern const int32_t FW_REPLAY_CMD_CODE[];

#endif
