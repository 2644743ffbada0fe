/* fw_text.h: the bench's text lines without printf (no float formatting, no library on a board).
 *
 * Every writer appends at p and returns the new end; the caller sizes the buffer and ends it with '\0'.
 * fwt_budget writes the budget line of the node and the bench programs (hil_bridge/pil/budgets.py parses it). */
#ifndef HOPFIELD_AUV_FW_TEXT_H
#define HOPFIELD_AUV_FW_TEXT_H

#include <stdint.h>

#include "platform.h"

static inline char *fwt_str(char *p, const char *s)
{
    while (*s != '\0')
        *p++ = *s++;
    return p;
}

static inline char *fwt_u64(char *p, uint64_t v)
{
    char tmp[20];
    int n = 0;
    do {
        tmp[n++] = (char)('0' + (int)(v % 10u));
        v /= 10u;
    } while (v != 0u);
    while (n > 0)
        *p++ = tmp[--n];
    return p;
}

static inline char *fwt_i64(char *p, int64_t v)
{
    if (v < 0) {
        *p++ = '-';
        return fwt_u64(p, (uint64_t)(-(v + 1)) + 1u);   /* INT64_MIN too */
    }
    return fwt_u64(p, (uint64_t)v);
}

static inline char *fwt_hex32(char *p, uint32_t v)
{
    static const char digits[] = "0123456789abcdef";
    *p++ = '0';
    *p++ = 'x';
    for (int shift = 28; shift >= 0; shift -= 4)
        *p++ = digits[(v >> shift) & 0xFu];
    return p;
}

/* "fw-budget steps=<u> instr_sum=<u64> instr_max=<u> instr_res=<u> stack_unused=<u> stack_size=<u>" */
static inline char *fwt_budget(char *p, uint64_t steps, uint64_t instr_sum, uint32_t instr_max)
{
    p = fwt_str(p, "fw-budget steps=");
    p = fwt_u64(p, steps);
    p = fwt_str(p, " instr_sum=");
    p = fwt_u64(p, instr_sum);
    p = fwt_str(p, " instr_max=");
    p = fwt_u64(p, instr_max);
    p = fwt_str(p, " instr_res=");
    p = fwt_u64(p, plat_instr_res());
    p = fwt_str(p, " stack_unused=");
    p = fwt_u64(p, plat_stack_unused());
    p = fwt_str(p, " stack_size=");
    return fwt_u64(p, plat_stack_size());
}

#endif
