/* fw_node.c: the firmware node on a serial line, the C twin of hil_bridge/nodes/firmware_node.py.
 *
 * Bytes come from plat_getc and go out through plat_write, framed as A5 5A LEN ID_LO ID_HI DATA CRC16
 * (CRC-16/CCITT-FALSE over LEN, ID and DATA); the payloads are the DBC's classic frames (dbc_frames.h,
 * generated from hil_bridge/can/auv_hil.dbc) with their E2E header (CRC-8 J1850 over the data ID and the
 * frame, alive counter, tick12).  The receiver checks what hil_bridge.can.codec.Receiver checks, in its order,
 * and counts every rejection by its reason (unknown_id, bad_length, bad_crc, session, conflict, out_of_range,
 * stale_tick, repeated_counter, skipped_counter).
 *
 * Lockstep (hil_bridge/links/can_link.py, firmware side): FW_STATUS + FW_COUNTERS (mode BOOT, tick 0) until the
 * plant's first HIL_SYNC (reset = 1, binds its session); tick k is stepped when its 8 sensor frames are
 * accepted (fresh), not fresh when a later tick's HIL_SYNC comes first or at the deadline (counted in idle
 * polls of plat_getc); the mission's operator commands at their tick; the 3 ACT_* frames after each step;
 * status (100 ms) and theta (1000 ms) at their cycle times in ticks (FW_STATUS_EVERY, FW_THETA_EVERY, computed
 * from the DBC and Ts by the build); the end on HIL_SYNC run = 0: status 0 when every planned tick
 * (FW_TICKS_PLANNED) ran and the vehicle is in MISSION, else 1; 1 when the plant is silent for FW_PLANT_LOST_S.
 *
 * The conversions of the physical values are the build's (FW_REAL): the f32 build uses float operations only
 * (value = (float)raw * scale + offset; raw = round-half-even((value - offset) / scale) in float); the fx32
 * build integer operations only, raw values straight into words and back (fw.h's formats; the DBC's scale is
 * 10^-dec and its offset off_q * scale, dbc_frames.h): sensor word = fx_div((raw + off_q) 2^f, 10^dec)
 * saturated, actuator raw = fx_div(word 10^dec, 2^f) - off_q clamped to the raw limits, float telemetry
 * fx_to_f32_bits(word, frac) clamped to [min|max] by its bits, integer telemetry the word of fraction 0.
 * hil_bridge.can.codec mirrors all of them (wire_real: single, fixed).  No malloc, no printf, no libm.
 * At the end: one budget line (instructions around fw_step), the receiver counts and the end reason. */
#include "fw_node.h"
#ifndef FWN_CODEC_ONLY
#include "fw.h"         /* the build: -DFW_BUILD_F32 | -DFW_BUILD_FX32 */
#include "platform.h"
#include "fw_text.h"
#endif
#include "dbc_frames.h"
#if defined(FW_BUILD_FX32)
#include "fw_fx.h"
#endif

#if defined(FW_BUILD_FX32)
typedef int32_t fwn_real;      /* the fx32 build: int32 words (fw.h's formats), integer conversions only */
#elif !defined(FWN_CODEC_ONLY)
/* the API's type (FW_REAL) and the conversions' (dbc_real: float in the f32 build) are separate: a value is
 * decoded in dbc_real and stored as FW_REAL, an actuator converted to dbc_real before it is encoded */
typedef FW_REAL fwn_real;
#else
typedef dbc_real fwn_real;     /* the host tests' codec build without a build define: double */
#endif

/* ---------------------------------------------------------------- framing ---------------------------------- */

uint16_t fr_crc16(const uint8_t *p, int n, uint16_t crc)
{
    int i, b;
    for (i = 0; i < n; i++) {
        crc ^= (uint16_t)(p[i] << 8);
        for (b = 0; b < 8; b++)
            crc = (crc & 0x8000u) ? (uint16_t)((crc << 1) ^ 0x1021u) : (uint16_t)(crc << 1);
    }
    return crc;
}

int fr_pack(uint8_t *out, uint16_t id, int is_fd, const uint8_t *data, int len)
{
    int i;
    uint16_t crc, wid = (uint16_t)(id | (is_fd ? FR_FD_FLAG : 0u));
    out[0] = FR_SYNC0;
    out[1] = FR_SYNC1;
    out[2] = (uint8_t)len;
    out[3] = (uint8_t)(wid & 0xFFu);
    out[4] = (uint8_t)(wid >> 8);
    for (i = 0; i < len; i++)
        out[5 + i] = data[i];
    crc = fr_crc16(out + 2, 3 + len, 0xFFFFu);
    out[5 + len] = (uint8_t)(crc & 0xFFu);
    out[6 + len] = (uint8_t)(crc >> 8);
    return len + FR_OVERHEAD;
}

enum { FR_S_SYNC0, FR_S_SYNC1, FR_S_LEN, FR_S_IDLO, FR_S_IDHI, FR_S_DATA, FR_S_CRCLO, FR_S_CRCHI };

void fr_init(fr_rx *f)
{
    f->state = FR_S_SYNC0;
    f->have = f->len = 0;
    f->id = f->crc_rx = 0;
    f->frames = f->bad_crc = f->bad_length = f->skipped_bytes = 0;
}

int fr_push(fr_rx *f, int byte)
{
    uint8_t b = (uint8_t)byte, hdr[3];
    uint16_t crc;
    switch (f->state) {
    case FR_S_SYNC0:
        if (b == FR_SYNC0)
            f->state = FR_S_SYNC1;
        else
            f->skipped_bytes++;
        return 0;
    case FR_S_SYNC1:
        if (b == FR_SYNC1)
            f->state = FR_S_LEN;
        else if (b != FR_SYNC0) {       /* A5 A5 5A: the second A5 may start the frame */
            f->skipped_bytes += 2;
            f->state = FR_S_SYNC0;
        } else
            f->skipped_bytes++;
        return 0;
    case FR_S_LEN:
        if (b > FR_MAX_DATA) {          /* no frame is that long: drop it, scan on from the next byte */
            f->bad_length++;
            f->state = FR_S_SYNC0;
            return 0;
        }
        f->len = b;
        f->have = 0;
        f->state = FR_S_IDLO;
        return 0;
    case FR_S_IDLO:
        f->id = b;
        f->state = FR_S_IDHI;
        return 0;
    case FR_S_IDHI:
        f->id = (uint16_t)(f->id | (b << 8));
        f->state = f->len ? FR_S_DATA : FR_S_CRCLO;
        return 0;
    case FR_S_DATA:
        f->data[f->have++] = b;
        if (f->have >= f->len)
            f->state = FR_S_CRCLO;
        return 0;
    case FR_S_CRCLO:
        f->crc_rx = b;
        f->state = FR_S_CRCHI;
        return 0;
    default:
        f->crc_rx = (uint16_t)(f->crc_rx | (b << 8));
        f->state = FR_S_SYNC0;
        hdr[0] = (uint8_t)f->len;
        hdr[1] = (uint8_t)(f->id & 0xFFu);
        hdr[2] = (uint8_t)(f->id >> 8);
        crc = fr_crc16(hdr, 3, 0xFFFFu);
        crc = fr_crc16(f->data, f->len, crc);
        if (crc != f->crc_rx) {
            f->bad_crc++;
            return 0;
        }
        f->frames++;
        return 1;
    }
}

/* ---------------------------------------------------------------- E2E and bit fields ----------------------- */

uint8_t e2e_crc8(uint16_t data_id, const uint8_t *frame, int len)
{
    /* CRC-8 SAE J1850 (poly 0x1D, init 0xFF, xor-out 0xFF) over the data ID (low, high) then frame[1..] */
    uint8_t crc = 0xFFu;
    int i, b;
    uint8_t byte;
    for (i = -2; i < len; i++) {
        if (i == 0)
            continue;
        byte = i == -2 ? (uint8_t)(data_id & 0xFFu) : i == -1 ? (uint8_t)(data_id >> 8) : frame[i];
        crc ^= byte;
        for (b = 0; b < 8; b++)
            crc = (crc & 0x80u) ? (uint8_t)((crc << 1) ^ 0x1Du) : (uint8_t)(crc << 1);
    }
    return (uint8_t)(crc ^ 0xFFu);
}

static uint32_t get_bits(const uint8_t *d, unsigned start, unsigned len)
{
    uint32_t v = 0;
    unsigned i = 0, bit, n, off;
    while (i < len) {
        bit = start + i;
        off = bit & 7u;
        n = 8u - off;
        if (n > len - i)
            n = len - i;
        v |= (uint32_t)((d[bit >> 3] >> off) & ((1u << n) - 1u)) << i;
        i += n;
    }
    return v;
}

static void put_bits(uint8_t *d, unsigned start, unsigned len, uint32_t v)
{
    unsigned i = 0, bit, n, off;
    uint8_t mask;
    while (i < len) {
        bit = start + i;
        off = bit & 7u;
        n = 8u - off;
        if (n > len - i)
            n = len - i;
        mask = (uint8_t)(((1u << n) - 1u) << off);
        d[bit >> 3] = (uint8_t)((d[bit >> 3] & ~mask) | (((v >> i) << off) & mask));
        i += n;
    }
}

#if defined(FW_BUILD_FX32)
/* ---- the fx32 build's conversions: integer only (hil_bridge.can.codec decode_word, encode_word,
 * encode_f32_word are the Python mirror; tests/test_fw_wire_fx32.py compares them) ---- */
static const int8_t FWN_SENS_F[VEH_N_SENS] = FW_SENSOR_FRAC;
static const int8_t FWN_ACT_F[VEH_N_ACT] = FW_ACTUATOR_FRAC;
static const int64_t FWN_POW10[10] = {1, 10, 100, 1000, 10000, 100000, 1000000, 10000000, 100000000, 1000000000};

/* a sensor's raw value straight into its word of fraction f: the word nearest (raw + off_q) 10^-dec (ties toward
 * +inf), saturated; (raw + off_q) 2^f < 2^61 is checked at generation (c_frames) */
static int32_t decode_word(const dbc_signal *s, int32_t raw, int f)
{
    return fx_sat(fx_div(((int64_t)raw + s->off_q) * ((int64_t)1 << f), FWN_POW10[s->dec]));
}

/* an actuator word of fraction f straight into its raw value: fx_div(q 10^dec, 2^f) - off_q clamped to the raw
 * limits; FX_NAN (non-finite): the invalid raw value, else raw_max (as the f32 build's NaN) */
static int32_t encode_word(const dbc_signal *s, int32_t q, int f)
{
    int64_t r;
    if (q == FX_NAN)
        return s->has_invalid ? s->invalid_raw : s->raw_max;
    r = fx_div((int64_t)q * FWN_POW10[s->dec], (int64_t)1 << f) - s->off_q;
    return r < s->raw_min ? s->raw_min : r > s->raw_max ? s->raw_max : (int32_t)r;
}

/* float32 bits ordered as their values (sign-magnitude -> two's complement) */
static int32_t f32_key(uint32_t b)
{
    return (b & 0x80000000u) ? -(int32_t)(b & 0x7FFFFFFFu) : (int32_t)b;
}

/* a float telemetry signal from its word: fx_to_f32_bits clamped to [minimum|maximum] by the bits; FX_NAN: NaN */
static uint32_t encode_f32_word(const dbc_signal *s, int32_t q, int f)
{
    uint32_t b;
    if (q == FX_NAN)
        return 0x7FC00000u;
    b = fx_to_f32_bits(q, f);
    if (f32_key(b) < f32_key(s->min_bits))
        return s->min_bits;
    if (f32_key(b) > f32_key(s->max_bits))
        return s->max_bits;
    return b;
}

/* a telemetry word as an integer (status: mode, fault bits, counters: fraction 0), truncated toward zero as
 * the f32 build's (int64_t) cast; FX_NAN: the largest (saturates to raw_max) */
static int64_t word_int(int32_t q, int f)
{
    if (q == FX_NAN)
        return INT64_MAX;
    return q >= 0 ? (int64_t)(q >> f) : -(int64_t)((-(int64_t)q) >> f);
}
#else
/* round half to even of a value inside the raw range (|t| < 2^31); exact: t - trunc(t) is exact */
static int32_t round_even(dbc_real t)
{
    int32_t i = (int32_t)t;
    dbc_real f = t - (dbc_real)i;
    if (f > (dbc_real)0.5 || (f == (dbc_real)0.5 && (i & 1)))
        i++;
    else if (f < (dbc_real)-0.5 || (f == (dbc_real)-0.5 && (i & 1)))
        i--;
    return i;
}

/* raw value of a scaled signal: saturated to [raw_min, raw_max]; non-finite -> the invalid raw value */
static int32_t encode_int(const dbc_signal *s, dbc_real v)
{
    dbc_real t;
    if (v - v != (dbc_real)0)                /* NaN or inf */
        return s->has_invalid ? s->invalid_raw : (v < (dbc_real)0 ? s->raw_min : s->raw_max);
    t = (v - s->offset) / s->scale;
    if (t <= (dbc_real)s->raw_min)
        return s->raw_min;
    if (t >= (dbc_real)s->raw_max)
        return s->raw_max;
    return round_even(t);
}

static uint32_t encode_f32(const dbc_signal *s, dbc_real v)
{
    union { float f; uint32_t u; } w;
    if (v - v != (dbc_real)0)
        return 0x7FC00000u;                  /* NaN: every receiver rejects it */
    if (v < s->minimum)
        v = s->minimum;
    else if (v > s->maximum)
        v = s->maximum;
    w.f = (float)v;
    return w.u;
}

#endif /* FW_BUILD_FX32 */

static int32_t saturate_count(int64_t v, const dbc_signal *s)
{
    return v < s->raw_min ? s->raw_min : v > s->raw_max ? s->raw_max : (int32_t)v;
}

/* one TX frame: header (tick12, alive) then the signals; CRC-8 last.  vec: the group's vector (actuators:
 * VEH_A_* indexed, frac 0 (null); status/theta: the telemetry, VEH_T_* indexed, frac: the fx32 build's fraction
 * of each telemetry word, fw_telemetry_frac; unused by the other builds) */
static void pack_tx(int fi, const fwn_real *vec, const int8_t *frac, uint32_t tick, int alive, uint32_t rejected,
                    uint8_t *data)
{
    const dbc_frame *fr = &DBC_TX_FRAMES[fi];
    int j;
    uint32_t raw;
#if !defined(FW_BUILD_FX32)
    (void)frac;
#endif
    for (j = 0; j < fr->length; j++)
        data[j] = 0;
    put_bits(data, 8, 4, (uint32_t)alive & 15u);
    put_bits(data, DBC_TICK_BITS, DBC_TICK_BITS, tick & 0xFFFu);
    for (j = 0; j < fr->n_signals; j++) {
        const dbc_signal *s = &DBC_TX_SIGNALS[fr->first_signal + j];
#if defined(FW_BUILD_FX32)
        if (s->kind == DBC_K_F32)
            raw = encode_f32_word(s, vec[s->index], frac ? frac[s->index] : 0);
#else
        if (s->kind == DBC_K_F32)
            raw = encode_f32(s, (dbc_real)vec[s->index]);
#endif
        else if (s->kind == DBC_K_TICK_HI)
            raw = (tick >> DBC_TICK_BITS);
        else if (s->index == DBC_ST_REJECTED)
            raw = (uint32_t)saturate_count((int64_t)rejected, s);
        else if (fi >= DBC_TX_STATUS_FIRST && fi < DBC_TX_STATUS_FIRST + DBC_TX_STATUS_N) {
            /* status values are integers (mode, fault bits masked to 16, counters saturating) */
#if defined(FW_BUILD_FX32)
            int64_t iv = word_int(vec[s->index], frac ? frac[s->index] : 0);
#else
            int64_t iv = (int64_t)vec[s->index];
#endif
            if (s->index == VEH_T_FAULTS_ACTIVE)
                iv &= 0xFFFF;
            raw = (uint32_t)saturate_count(iv, s);
        } else
#if defined(FW_BUILD_FX32)
            raw = (uint32_t)encode_word(s, vec[s->index], frac ? frac[s->index] : FWN_ACT_F[s->index]);
#else
            raw = (uint32_t)encode_int(s, (dbc_real)vec[s->index]);
#endif
        put_bits(data, s->start, s->length, s->length < 32 ? raw & ((1u << s->length) - 1u) : raw);
    }
    data[0] = e2e_crc8(fr->data_id, data, fr->length);
}

/* ---------------------------------------------------------------- receiver --------------------------------- */

typedef struct {
    int have_last;
    int last_alive;
    int64_t last_tick;
    uint64_t last_content;
    int64_t frame_tick;          /* -1: none accepted since the last reset */
} rx_slot;

typedef struct {
    rx_slot slot[DBC_N_RX_FRAMES];
    int have_exp[2];             /* sync, sensor */
    int64_t expected[2];
    int64_t counts[RX_N_REASONS];
    int64_t conflicts[2];
    int session_bound;
    uint32_t session;
    int64_t resets;
    /* decoded values of the last accepted frames */
    int64_t sync_tick;
    int sync_reset, sync_run;
} rx_state;

static void rx_forget(rx_state *rx, int have, int64_t tick)
{
    int i;
    for (i = 0; i < DBC_N_RX_FRAMES; i++) {
        rx->slot[i].have_last = 0;
        rx->slot[i].frame_tick = -1;
    }
    rx->have_exp[0] = rx->have_exp[1] = have;
    rx->expected[0] = rx->expected[1] = tick;
}

static void rx_init(rx_state *rx)
{
    int i;
    for (i = 0; i < RX_N_REASONS; i++)
        rx->counts[i] = 0;
    rx->conflicts[0] = rx->conflicts[1] = 0;
    rx->session_bound = 0;
    rx->session = 0;
    rx->resets = 0;
    rx->sync_tick = -1;
    rx->sync_reset = rx->sync_run = 0;
    rx_forget(rx, 0, 0);
}

static int rx_reject(rx_state *rx, int reason)
{
    rx->counts[reason]++;
    return reason;
}

/* codec.Receiver.feed_raw for the sync and sensor frames (classic set); decoded sensors go to sens */
static int rx_feed(rx_state *rx, uint16_t wid, const uint8_t *data, int len, fwn_real *sens)
{
    int fi, j, g, ok = 1, reset = 0, alive, have_full = 0, step;
    const dbc_frame *fr = 0;
    rx_slot *sl;
    uint32_t tick12, r, session = 0;
    int64_t full = 0, ref, d;
    uint64_t raw = 0, content;
#if defined(FW_BUILD_FX32)
    int32_t scratch[DBC_RX_MAX_SIGNALS];
#else
    dbc_real scratch[DBC_RX_MAX_SIGNALS];
#endif
    int64_t iscratch[DBC_RX_MAX_SIGNALS];
    uint16_t id = (uint16_t)(wid & 0x7FFu);

    for (fi = 0; fi < DBC_N_RX_FRAMES; fi++)
        if (DBC_RX_FRAMES[fi].id == id && !(wid & 0x7800u))
            break;
    if (fi == DBC_N_RX_FRAMES)
        return rx_reject(rx, RX_UNKNOWN_ID);
    fr = &DBC_RX_FRAMES[fi];
    sl = &rx->slot[fi];
    g = fi < DBC_RX_SENSOR_FIRST ? 0 : 1;
    if (len != fr->length)
        return rx_reject(rx, RX_BAD_LENGTH);
    if (data[0] != e2e_crc8(fr->data_id, data, len))
        return rx_reject(rx, RX_BAD_CRC);
    for (j = 0; j < 8 && j < len; j++)
        raw |= (uint64_t)data[j] << (8 * j);
    alive = (int)((raw >> 8) & 15u);
    tick12 = (uint32_t)((raw >> 12) & 0xFFFu);
    for (j = 0; j < fr->n_signals; j++) {
        const dbc_signal *s = &DBC_RX_SIGNALS[fr->first_signal + j];
        int32_t v;
        r = get_bits(data, s->start, s->length);
        if (s->is_signed && s->length < 32 && (r >> (s->length - 1)))
            v = (int32_t)(r | ~((1u << s->length) - 1u));
        else
            v = (int32_t)r;
        if (s->is_signed && s->length == 32)
            v = (int32_t)r;
        if (!s->is_signed && s->length == 32 && r > 0x7FFFFFFFu)
            v = s->raw_max;      /* never in the bench's DBC: no unsigned 32-bit scaled signal */
        iscratch[j] = v;
        if (s->kind == DBC_K_TICK_FULL) {
            full = ((int64_t)r << DBC_TICK_BITS) | tick12;
            have_full = 1;
            continue;
        }
        if (s->index == DBC_ST_SESSION) {
            session = r;
            continue;
        }
        if (v < s->raw_min || v > s->raw_max)
            ok = 0;
#if defined(FW_BUILD_FX32)
        scratch[j] = s->index >= 0 ? decode_word(s, v, FWN_SENS_F[s->index]) : 0;   /* integer only */
#else
        scratch[j] = (dbc_real)v * s->scale + s->offset;   /* the build's conversion (f32: float ops) */
#endif
        if (s->index == DBC_ST_RESET && v == 1)
            reset = 1;
    }
    if (!have_full) {
        ref = rx->have_exp[g] ? rx->expected[g] : sl->have_last ? sl->last_tick : (int64_t)tick12;
        d = (int64_t)(((int32_t)tick12 - (int32_t)(ref & 0xFFF) + 2048) & 0xFFF) - 2048;
        full = ref + d;
    }
    if (g == 0 && rx->session_bound && session != rx->session)
        return rx_reject(rx, RX_SESSION);                  /* HIL_SYNC of another plant session */
    content = raw >> 12;
    if (sl->have_last && content != sl->last_content && !(reset && !rx->session_bound)
        && ((alive == sl->last_alive && full - sl->last_tick > -DBC_ALIVE_MOD && full - sl->last_tick < DBC_ALIVE_MOD)
            || full == sl->last_tick)) {
        rx->conflicts[g]++;                                /* a second sender on this ID */
        return rx_reject(rx, RX_CONFLICT);
    }
    if (!ok) {
        sl->have_last = 1;
        sl->last_alive = alive;
        sl->last_tick = full;
        sl->last_content = content;
        return rx_reject(rx, RX_OUT_OF_RANGE);
    }
    if (reset) {
        rx_forget(rx, 1, full);
        rx->resets++;
    } else {
        if ((rx->have_exp[g] && full < rx->expected[g]) || (sl->have_last && full < sl->last_tick))
            return rx_reject(rx, RX_STALE_TICK);
        if (sl->have_last) {
            step = (alive - sl->last_alive) & 15;
            if (step == 0)
                return rx_reject(rx, RX_REPEATED_COUNTER);
            if (step > 1) {
                sl->last_alive = alive;
                sl->last_tick = full;
                sl->last_content = content;
                return rx_reject(rx, RX_SKIPPED_COUNTER);
            }
        }
    }
    sl->have_last = 1;
    sl->last_alive = alive;
    sl->last_tick = full;
    sl->last_content = content;
    if (reset && !rx->session_bound && g == 0) {
        rx->session_bound = 1;                             /* bound: the first start */
        rx->session = session;
    }
    for (j = 0; j < fr->n_signals; j++) {
        const dbc_signal *s = &DBC_RX_SIGNALS[fr->first_signal + j];
        if (s->index >= 0)
            sens[s->index] = (fwn_real)scratch[j];
        else if (s->index == DBC_ST_RESET)
            rx->sync_reset = (int)iscratch[j];
        else if (s->index == DBC_ST_RUN)
            rx->sync_run = (int)iscratch[j];
    }
    if (g == 0)
        rx->sync_tick = full;
    sl->frame_tick = full;
    rx->counts[0]++;
    return RX_ACCEPTED;
}

/* ---------------------------------------------------------------- host test harness ------------------------ */
#ifdef FWN_TEST_HARNESS

static rx_state test_rx;

#if defined(FW_BUILD_FX32)
/* the fx32 build: words in (frac: null for an actuator frame, else the telemetry fractions), words out */
int fwn_test_pack_tx_q(int frame, const int32_t *words, const int8_t *frac, uint32_t tick, int alive,
                       uint32_t rejected, uint8_t *out)
{
    if (frame < 0 || frame >= DBC_N_TX_FRAMES)
        return -1;
    pack_tx(frame, words, frac, tick, alive, rejected, out);
    return DBC_TX_FRAMES[frame].length;
}
#else
int fwn_test_pack_tx(int frame, const double *values, uint32_t tick, int alive, uint32_t rejected, uint8_t *out)
{
    fwn_real vec[VEH_N_TELEM];
    int i;
    if (frame < 0 || frame >= DBC_N_TX_FRAMES)
        return -1;
    for (i = 0; i < VEH_N_TELEM; i++)
        vec[i] = (fwn_real)values[i];
    pack_tx(frame, vec, 0, tick, alive, rejected, out);
    return DBC_TX_FRAMES[frame].length;
}
#endif

int fwn_test_rx_reset(void)
{
    rx_init(&test_rx);
    return 0;
}

#if defined(FW_BUILD_FX32)
int fwn_test_rx_feed_q(uint16_t id, const uint8_t *data, int len, int32_t *sensors, int64_t *sync_out,
                       int64_t *counts)
{
    int i, r = rx_feed(&test_rx, id, data, len, sensors);
#else
int fwn_test_rx_feed(uint16_t id, const uint8_t *data, int len, double *sensors, int64_t *sync_out, int64_t *counts)
{
    fwn_real sens[VEH_N_SENS];
    int i, r;
    for (i = 0; i < VEH_N_SENS; i++)
        sens[i] = (fwn_real)sensors[i];
    r = rx_feed(&test_rx, id, data, len, sens);
    for (i = 0; i < VEH_N_SENS; i++)
        sensors[i] = (double)sens[i];
#endif
    sync_out[0] = test_rx.sync_tick;
    sync_out[1] = test_rx.sync_reset;
    sync_out[2] = test_rx.sync_run;
    sync_out[3] = test_rx.session_bound ? (int64_t)test_rx.session : -1;
    for (i = 0; i < RX_N_REASONS; i++)
        counts[i] = test_rx.counts[i];
    return r;
}

/* push a byte stream through the deframer and the receiver; counts: [frames, bad_crc, bad_length, skipped_bytes,
 * then the RX_N_REASONS receiver counts]; ids: the IDs of the good frames (at most max_ids) */
int fwn_test_stream(const uint8_t *bytes, int n, int64_t *counts, uint16_t *ids, int max_ids)
{
    static fr_rx f;
    fwn_real sens[VEH_N_SENS];
    int i, nid = 0;
    fr_init(&f);
    rx_init(&test_rx);
    for (i = 0; i < VEH_N_SENS; i++)
        sens[i] = (fwn_real)0;
    for (i = 0; i < n; i++)
        if (fr_push(&f, bytes[i])) {
            if (nid < max_ids)
                ids[nid] = f.id;
            nid++;
            rx_feed(&test_rx, f.id, f.data, f.len, sens);
        }
    counts[0] = f.frames;
    counts[1] = f.bad_crc;
    counts[2] = f.bad_length;
    counts[3] = f.skipped_bytes;
    for (i = 0; i < RX_N_REASONS; i++)
        counts[4 + i] = test_rx.counts[i];
    return nid;
}
#endif /* FWN_TEST_HARNESS */

#ifndef FWN_CODEC_ONLY
/* ---------------------------------------------------------------- the node --------------------------------- */

/* The run's settings come from the build (hil_bridge/pil/host.py node_defines); without them, those of the main
 * job (the 300 s waypoint mission at Ts = 0.1 s: status every 100 ms, theta every 1 s), so the file compiles on
 * its own (tests/test_fw_standalone.py holds these equal to node_defines of that mission). */
#ifndef FW_TICKS_PLANNED
#define FW_TICKS_PLANNED 3001
#endif
#ifndef FW_STATUS_EVERY
#define FW_STATUS_EVERY 1
#endif
#ifndef FW_THETA_EVERY
#define FW_THETA_EVERY 10
#endif
#ifndef FW_IDLE_POLLS_PER_S
#define FW_IDLE_POLLS_PER_S 1000     /* plat_getc waits about 1 ms when no byte is there (host: poll()) */
#endif
/* a bound in idle polls, at least one: a wait always lets one idle poll pass (the bytes of a frame group that
 * are still on their way are not missed when a board's idle poll is long: mps2 sleeps up to a SysTick wrap) */
#define FW_POLLS(s_milli) ((int64_t)(s_milli) * FW_IDLE_POLLS_PER_S >= 1000 \
                           ? (int64_t)(s_milli) * FW_IDLE_POLLS_PER_S / 1000 : (int64_t)1)
#define FW_HELLO_MS 50               /* announcement period before the first HIL_SYNC */
#define FW_START_TIMEOUT_MS 30000    /* the node's --start-timeout */
/* The lockstep waits. A board's build sets longer ones (hil_bridge/pil/run.py): its idle poll ends at the next
 * SysTick wrap, whose phase is arbitrary, so a bound of one poll can end a moment after it began, before the
 * rest of a frame group arrived (measured: 16 of 3001 ticks stepped without sensors on mps2-an386). */
#ifndef FW_SENSOR_WAIT_MS
#define FW_SENSOR_WAIT_MS 250        /* lockstep: after the tick's HIL_SYNC */
#endif
#ifndef FW_TICK_TIMEOUT_MS
#define FW_TICK_TIMEOUT_MS 500       /* lockstep: after the previous step without a HIL_SYNC of the tick */
#endif
#ifndef FW_PLANT_LOST_MS
#define FW_PLANT_LOST_MS 3000        /* --plant-lost */
#endif

static int64_t rx_rejected(const rx_state *rx)
{
    int64_t n = 0;
    int i;
    for (i = 1; i < RX_N_REASONS; i++)
        n += rx->counts[i];
    return n;
}

static int rx_sensors_complete(const rx_state *rx, int64_t tick)
{
    int i;
    for (i = DBC_RX_SENSOR_FIRST; i < DBC_RX_SENSOR_FIRST + DBC_RX_SENSOR_N; i++)
        if (rx->slot[i].frame_tick != tick)
            return 0;
    return 1;
}

typedef struct {
    int cmd_tick, cmd;
} fwn_cmd;

static fw_state g_fw;
static rx_state g_rx;
static fr_rx g_fr;
static fwn_real g_sens[VEH_N_SENS];
static fwn_real g_act[VEH_N_ACT];
static int g_alive[DBC_N_TX_FRAMES];
static uint8_t g_out[DBC_N_TX_FRAMES * (FR_MAX_DATA + FR_OVERHEAD)];
static int64_t g_clock;              /* idle polls so far: the node's only clock */
static int g_started, g_stopped;
static int64_t g_sync_tick = -1, g_t_sync;
static const fwn_cmd g_cmds[FW_N_MISSION_COMMANDS] = FW_MISSION_COMMANDS;
#if defined(FW_BUILD_FX32)
#define FWN_TEL_FRAC fw_telemetry_frac(&g_fw)     /* the telemetry words' fractions */
#else
#define FWN_TEL_FRAC 0
#endif




static void send_group(int first, int n, const fwn_real *vec, const int8_t *frac, uint32_t tick)
{
    uint8_t data[FR_MAX_DATA];
    int i, len = 0;
    uint32_t rejected = (uint32_t)rx_rejected(&g_rx);
    for (i = first; i < first + n; i++) {
        pack_tx(i, vec, frac, tick, g_alive[i], rejected, data);
        g_alive[i] = (g_alive[i] + 1) & 15;
        len += fr_pack(g_out + len, DBC_TX_FRAMES[i].id, DBC_TX_FRAMES[i].is_fd, data, DBC_TX_FRAMES[i].length);
    }
    plat_write(g_out, len);
}

static void send_hello(void)
{
    static fwn_real zero[VEH_N_TELEM];   /* mode BOOT, no faults, no overflow */
    send_group(DBC_TX_STATUS_FIRST, DBC_TX_STATUS_N, zero, 0, 0);
}

/* the next frame's verdict: -1 nothing (an idle poll passed), else RX_* */
static int poll_link(int *is_sync)
{
    int c = plat_getc(), r;
    *is_sync = 0;
    if (c < 0) {
        g_clock++;
        return -1;
    }
    if (!fr_push(&g_fr, c))
        return -2;
    r = rx_feed(&g_rx, g_fr.id, g_fr.data, g_fr.len, g_sens);
    if (r == RX_ACCEPTED && (g_fr.id & 0x7FFu) == DBC_RX_FRAMES[DBC_RX_SYNC_FIRST].id && g_rx.session_bound) {
        *is_sync = 1;                /* only the bound session's HIL_SYNC starts, steers or stops */
        g_sync_tick = g_rx.sync_tick;
        g_t_sync = g_clock;
        g_started = 1;
        if (!g_rx.sync_run)
            g_stopped = 1;
    }
    return r;
}

static int wait_start(void)
{
    int64_t t_end = g_clock + FW_POLLS(FW_START_TIMEOUT_MS), next_hello = g_clock;
    int is_sync;
    while (!g_started) {
        if (g_clock >= t_end)
            return 0;
        if (g_clock >= next_hello) {
            send_hello();
            next_hello = g_clock + FW_POLLS(FW_HELLO_MS);
        }
        poll_link(&is_sync);
    }
    return 1;
}

/* FirmwareEndpoint.wait_sensors: 1 when the sensors of tick are accepted; *silent: nothing heard */
static int wait_sensors(int64_t tick, int64_t t_prev, int *silent)
{
    int64_t deadline = t_prev + FW_POLLS(FW_TICK_TIMEOUT_MS), acc0 = g_rx.counts[0];
    int fresh = 0, is_sync, r;
    g_rx.have_exp[1] = 1;
    g_rx.expected[1] = tick;
    if (g_sync_tick >= tick) {
        if (g_sync_tick == tick) {
            if (g_t_sync + FW_POLLS(FW_SENSOR_WAIT_MS) < deadline)
                deadline = g_t_sync + FW_POLLS(FW_SENSOR_WAIT_MS);
        } else
            deadline = 0;
    }
    for (;;) {
        if (rx_sensors_complete(&g_rx, tick)) {
            fresh = 1;
            break;
        }
        if (g_stopped || g_clock >= deadline)
            break;
        r = poll_link(&is_sync);
        if (r == RX_ACCEPTED && is_sync) {
            if (g_sync_tick == tick) {
                if (g_t_sync + FW_POLLS(FW_SENSOR_WAIT_MS) < deadline)
                    deadline = g_t_sync + FW_POLLS(FW_SENSOR_WAIT_MS);
            } else if (g_sync_tick > tick) {
                fresh = rx_sensors_complete(&g_rx, tick);   /* the plant moved on */
                break;
            }
        }
    }
    *silent = g_rx.counts[0] == acc0 && !fresh && g_sync_tick < tick;
    return fresh;
}

static void report_end(int status, int64_t ticks, const char *why, int64_t why_tick, uint64_t steps,
                       uint64_t instr_sum, uint32_t instr_max)
{
    static const char *const names[RX_N_REASONS] = {
        "accepted", "unknown_id", "bad_frame", "bad_length", "bad_crc", "out_of_range", "stale_tick",
        "repeated_counter", "skipped_counter", "conflict", "session", "auth"};
    char line[400], *p;
    int i;
    const FW_REAL *tel = fw_telemetry(&g_fw);

    p = fwt_budget(line, steps, instr_sum, instr_max);
    *p = 0;
    plat_report(line);

    p = fwt_str(line, "fw-rx");
    for (i = 0; i < RX_N_REASONS; i++) {
        *p++ = ' ';
        p = fwt_str(p, names[i]);
        *p++ = '=';
        p = fwt_i64(p, g_rx.counts[i]);
    }
    p = fwt_str(p, " link_frames=");
    p = fwt_u64(p, g_fr.frames);
    p = fwt_str(p, " link_bad_crc=");
    p = fwt_u64(p, g_fr.bad_crc);
    p = fwt_str(p, " link_bad_length=");
    p = fwt_u64(p, g_fr.bad_length);
    p = fwt_str(p, " link_skipped_bytes=");
    p = fwt_u64(p, g_fr.skipped_bytes);
    *p = 0;
    plat_report(line);

    p = fwt_str(line, "fw-end status=");
    p = fwt_i64(p, status);
    p = fwt_str(p, " ticks=");
    p = fwt_i64(p, ticks);
    p = fwt_str(p, " mode=");
    p = fwt_i64(p, (int64_t)tel[VEH_T_MODE]);
    p = fwt_str(p, " reason=");
    p = fwt_str(p, why);
    if (why_tick >= 0)
        p = fwt_i64(p, why_tick);
    *p = 0;
    plat_report(line);
}

#if defined(FW_TEST_FAULT_AT_TICK) || defined(FW_TEST_HANG_AT_TICK)
/* The PIL tests' firmware that misbehaves on purpose at one tick: an undefined instruction (a HardFault on the
 * board: its fault line and exit 3) or a spin that never returns (the MCU hangs). */
static void test_hooks(int64_t k)
{
#ifdef FW_TEST_FAULT_AT_TICK
    if (k == FW_TEST_FAULT_AT_TICK)
        __builtin_trap();               /* udf on ARM */
#endif
#ifdef FW_TEST_HANG_AT_TICK
    if (k == FW_TEST_HANG_AT_TICK) {
        volatile int spin = 1;
        while (spin) {
        }
    }
#endif
}
#endif

int fw_node_run(void)
{
    int64_t k, t_prev, t_heard, t_end_wait = -1, conflicts_seen = 0;
    int status = 1, fresh, silent, i, mode, err;
    const char *why = "";
    int64_t why_tick = -1, done = 0;
    uint64_t steps = 0, instr_sum = 0;
    uint32_t instr_max = 0, t0, dt;
    const FW_REAL *tel;

    fr_init(&g_fr);
    rx_init(&g_rx);
    for (i = 0; i < VEH_N_SENS; i++)
        g_sens[i] = (fwn_real)0;
    for (i = 0; i < DBC_N_TX_FRAMES; i++)
        g_alive[i] = 0;
    err = fw_init(&g_fw, &FW_IMAGE);
    if (err) {
        char line[64], *p = fwt_str(line, "fw-end status=2 ticks=0 mode=0 reason=fw_init failed: ");
        p = fwt_i64(p, err);
        *p = 0;
        plat_report(line);
        return 2;
    }
    if (!wait_start()) {
        report_end(1, 0, "no HIL_SYNC from the plant within the start timeout", -1, 0, 0, 0);
        return 1;
    }
    k = g_sync_tick > 0 ? g_sync_tick : 0;
    t_prev = t_heard = g_clock;
    for (;;) {
        fresh = wait_sensors(k, t_prev, &silent);
        if (fresh || !silent)
            t_heard = g_clock;
        tel = fw_telemetry(&g_fw);
        mode = (int)tel[VEH_T_MODE];
        if (g_stopped && !fresh) {
            if (k >= FW_TICKS_PLANNED && mode == VEH_MISSION) {
                status = 0;
                why = "run complete: plant stopped the run at tick ";
            } else if (k >= FW_TICKS_PLANNED) {
                why = mode == VEH_FAILSAFE ? "run ended in FAILSAFE: the mission could not finish; tick "
                                           : "run ended outside MISSION: the mission was not flown to its end; tick ";
            } else
                why = "plant stopped the run early at tick ";
            why_tick = g_sync_tick;
            break;
        }
        if (g_clock - t_heard > FW_POLLS(FW_PLANT_LOST_MS)) {
            why = "plant lost: no frame from the plant within --plant-lost; stopped after tick ";
            why_tick = k - 1;
            break;
        }
        if (k >= FW_TICKS_PLANNED) {
            /* every planned tick ran: only the plant's stop is missing (bounded) */
            if (t_end_wait < 0)
                t_end_wait = g_clock + FW_POLLS(FW_PLANT_LOST_MS);
            else if (g_clock > t_end_wait) {
                why = "plant lost: no stop from the plant after the last planned tick ";
                why_tick = k - 1;
                break;
            }
            t_prev = g_clock;
            continue;
        }
        if (g_rx.counts[RX_CONFLICT] + g_rx.counts[RX_SESSION] > conflicts_seen) {
            conflicts_seen = g_rx.counts[RX_CONFLICT] + g_rx.counts[RX_SESSION];
            fw_command(&g_fw, FW_CMD_LINK_CONFLICT, (FW_REAL)0);   /* a second sender: fail safe now */
        }
        for (i = 0; i < FW_N_MISSION_COMMANDS; i++)
            if (g_cmds[i].cmd_tick == k)
                fw_command(&g_fw, g_cmds[i].cmd, (FW_REAL)0);
#if defined(FW_TEST_FAULT_AT_TICK) || defined(FW_TEST_HANG_AT_TICK)
        test_hooks(k);                  /* test builds only (tests/test_pil_mcu.py): never defined in a run */
#endif
        t0 = plat_instr();
        fw_step(&g_fw, g_sens, fresh, g_act);
        dt = plat_instr() - t0;
        steps++;
        instr_sum += dt;
        if (dt > instr_max)
            instr_max = dt;
        send_group(DBC_TX_ACTUATOR_FIRST, DBC_TX_ACTUATOR_N, g_act, 0, (uint32_t)k);
        tel = fw_telemetry(&g_fw);
        if (k % FW_THETA_EVERY == 0)            /* a theta tick sends the status too, one write */
            send_group(DBC_TX_STATUS_FIRST, DBC_TX_STATUS_N + DBC_TX_THETA_N, tel, FWN_TEL_FRAC, (uint32_t)k);
        else if (k % FW_STATUS_EVERY == 0)
            send_group(DBC_TX_STATUS_FIRST, DBC_TX_STATUS_N, tel, FWN_TEL_FRAC, (uint32_t)k);
        t_prev = g_clock;
        k++;
        done = k;
    }
    report_end(status, done, why, why_tick, steps, instr_sum, instr_max);
    return status;
}
#endif
