/* fw_node.h: the firmware node over a serial line (fw_node.c): the DBC frames of hil_bridge/can/auv_hil.dbc,
 * E2E-protected, framed for the byte stream, in lockstep with the plant node. */
#ifndef HOPFIELD_AUV_FW_NODE_H
#define HOPFIELD_AUV_FW_NODE_H

#include <stdint.h>

/* framing of one DBC frame on the byte stream: A5 5A LEN ID_LO ID_HI DATA[LEN] CRC_LO CRC_HI */
#define FR_SYNC0 0xA5u
#define FR_SYNC1 0x5Au
#define FR_MAX_DATA 64
#define FR_FD_FLAG 0x8000u
#define FR_OVERHEAD 7

/* the outcome of rx_feed: the reasons of hil_bridge.can.codec.Reason, same numbers */
enum {
    RX_ACCEPTED = 0, RX_UNKNOWN_ID = 1, RX_BAD_FRAME = 2, RX_BAD_LENGTH = 3, RX_BAD_CRC = 4, RX_OUT_OF_RANGE = 5,
    RX_STALE_TICK = 6, RX_REPEATED_COUNTER = 7, RX_SKIPPED_COUNTER = 8, RX_CONFLICT = 9, RX_SESSION = 10,
    RX_AUTH = 11, RX_N_REASONS = 12
};

/* serial deframer: scans for the sync bytes, checks LEN and the CRC-16, resynchronizes after a bad frame */
typedef struct {
    int state, have, len;
    uint16_t id, crc_rx;
    uint8_t data[FR_MAX_DATA];
    uint32_t frames, bad_crc, bad_length, skipped_bytes;
} fr_rx;

uint16_t fr_crc16(const uint8_t *p, int n, uint16_t crc);   /* CRC-16/CCITT-FALSE step (init 0xFFFF) */
int fr_pack(uint8_t *out, uint16_t id, int is_fd, const uint8_t *data, int len);   /* bytes written */
void fr_init(fr_rx *f);
int fr_push(fr_rx *f, int byte);     /* 1: a good frame is in f->id (FR_FD_FLAG bit), f->len, f->data */

uint8_t e2e_crc8(uint16_t data_id, const uint8_t *frame, int len);   /* CRC-8 J1850 over data ID, frame[1..] */

#ifdef FWN_TEST_HARNESS
/* the host test harness (ctypes; built with -DFWN_TEST_HARNESS): pack a TX frame from the build's values /
 * decode an RX frame into them (doubles; the fx32 build: words, the *_q functions) */
#if defined(FW_BUILD_FX32)
int fwn_test_pack_tx_q(int frame, const int32_t *words, const int8_t *frac, uint32_t tick, int alive,
                       uint32_t rejected, uint8_t *out);
int fwn_test_rx_feed_q(uint16_t id, const uint8_t *data, int len, int32_t *sensors, int64_t *sync_out,
                       int64_t *counts);
#else
int fwn_test_pack_tx(int frame, const double *values, uint32_t tick, int alive, uint32_t rejected, uint8_t *out);
int fwn_test_rx_feed(uint16_t id, const uint8_t *data, int len, double *sensors, int64_t *sync_out, int64_t *counts);
#endif
int fwn_test_rx_reset(void);
int fwn_test_stream(const uint8_t *bytes, int n, int64_t *counts, uint16_t *ids, int max_ids);
#endif

int fw_node_run(void);

#endif
