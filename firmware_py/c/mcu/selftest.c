/* Bring-up self-test of the board hooks (platform.h) on the emulated Cortex-M: uses nothing but the hooks.
 *
 * Protocol on the link: ASCII command lines ending in '\n' (at most LINE_MAX bytes; a longer line is
 * answered "? overlong"); every answer is one line.
 *   e<text>  echo: the line comes back as it was sent ("e<text>\n")
 *   l<N>     run the known loop of N >= 1 iterations (2 instructions each: subs, bne) between two reads of
 *            plat_instr: "l n=<N> instr=<counted> res=<resolution>"
 *   s<N>     touch N bytes of stack (clamped below the reserved size): "s n=<N> unused=<U> size=<S>"
 *   d        the initialized .data word and a .bss word: "d data=0xc0ffee42 bss=0x00000000" (QEMU loads
 *            .data at its flash load address only, so the value shows the reset handler's copy)
 *   o        overflow the stack: touch 256 bytes more than it has (below RAM, where QEMU ignores the
 *            writes): "o unused=0"
 *   m        one single-precision multiply 1.5f * 2.25f (the FPU on the M4F, libgcc on the M3):
 *            "m bits=0x40580000"
 *   r<text>  plat_report(text) (semihosting, not the link), then "r ok"
 *   f        a HardFault (an undefined instruction): the fault line, exit 3
 *   h        hang (for the launcher's timeout and stop)
 *   q<N>     report the budget line of the loops run so far (each loop is a "step"), then exit N
 * On start it reports "fw-selftest ready fpu=<0|1>".
 */
#include <stdint.h>

#include "../platform.h"
#include "../fw_text.h"

#define LINE_MAX 255
#define STACK_MARGIN 512u /* what the self-test's own frames need above the touched depth */

static char line[LINE_MAX + 1];
static char out[LINE_MAX + 64];
static uint32_t steps, instr_max;
static uint64_t instr_sum;
static volatile uint8_t sink; /* keeps the touched stack array alive */
static volatile uint32_t data_word = 0xC0FFEE42u;
static volatile uint32_t bss_word;




static uint32_t parse_u32(const char *s)
{
    uint32_t v = 0u;
    while (*s >= '0' && *s <= '9' && v < 100000000u)
        v = v * 10u + (uint32_t)(*s++ - '0');
    return v;
}

static void send(char *end)
{
    *end++ = '\n';
    plat_write((const uint8_t *)out, (int)(end - out));
}

/* the known loop: exactly 2 instructions per iteration, n >= 1 */
static uint32_t __attribute__((noinline)) known_loop(uint32_t n)
{
    uint32_t t0 = plat_instr();
    __asm__ volatile("1: subs %0, %0, #1\n\tbne 1b" : "+r"(n) : : "cc");
    return plat_instr() - t0;
}

/* writes every byte of an n-byte stack array, so the painted stack loses at least n bytes */
static uint8_t __attribute__((noinline)) touch_stack(uint32_t n)
{
    volatile uint8_t buf[n];
    for (uint32_t i = 0; i < n; i++)
        buf[i] = (uint8_t)i;
    return buf[n - 1u];
}

static void fault(void)
{
    __asm__ volatile("udf #0");
}

static void command(int len)
{
    char *p = out;
    line[len] = '\0';
    switch (line[0]) {
    case 'e':
        for (int i = 0; i < len; i++)
            *p++ = line[i];
        break;
    case 'l': {
        uint32_t n = parse_u32(line + 1);
        if (n == 0u)
            n = 1u;
        uint32_t instr = known_loop(n);
        steps++;
        instr_sum += instr;
        if (instr > instr_max)
            instr_max = instr;
        p = fwt_str(p, "l n=");
        p = fwt_u64(p, n);
        p = fwt_str(p, " instr=");
        p = fwt_u64(p, instr);
        p = fwt_str(p, " res=");
        p = fwt_u64(p, plat_instr_res());
        break;
    }
    case 's': {
        uint32_t n = parse_u32(line + 1), size = plat_stack_size();
        uint32_t limit = size > STACK_MARGIN ? size - STACK_MARGIN : 0u;
        if (n > limit)
            n = limit;
        if (n > 0u)
            sink = touch_stack(n);
        p = fwt_str(p, "s n=");
        p = fwt_u64(p, n);
        p = fwt_str(p, " unused=");
        p = fwt_u64(p, plat_stack_unused());
        p = fwt_str(p, " size=");
        p = fwt_u64(p, size);
        break;
    }
    case 'o':
        sink = touch_stack(plat_stack_size() + 256u);
        p = fwt_str(p, "o unused=");
        p = fwt_u64(p, plat_stack_unused());
        break;
    case 'd':
        p = fwt_str(p, "d data=");
        p = fwt_hex32(p, data_word);
        p = fwt_str(p, " bss=");
        p = fwt_hex32(p, bss_word);
        break;
    case 'm': {
        volatile float a = 1.5f, b = 2.25f;
        float c = a * b;
        union {
            float f;
            uint32_t u;
        } bits;
        bits.f = c;
        p = fwt_str(p, "m bits=");
        p = fwt_hex32(p, bits.u);
        break;
    }
    case 'r':
        plat_report(line + 1);
        p = fwt_str(p, "r ok");
        break;
    case 'f':
        fault();
        return;
    case 'h':
        for (;;) {
        }
    case 'q': {
        p = fwt_budget(p, steps, instr_sum, instr_max);
        *p = '\0';
        plat_report(out);
        plat_exit((int)parse_u32(line + 1));
        return;
    }
    default:
        p = fwt_str(p, "? unknown");
        break;
    }
    send(p);
}

int main(void)
{
    int len = 0, overlong = 0;
    plat_init();
#ifdef __ARM_FP
    plat_report("fw-selftest ready fpu=1");
#else
    plat_report("fw-selftest ready fpu=0");
#endif
    for (;;) {
        int c = plat_getc();
        if (c < 0)
            continue;
        if (c == '\n') {
            if (overlong)
                send(fwt_str(out, "? overlong"));
            else
                command(len);
            len = 0;
            overlong = 0;
        } else if (len < LINE_MAX) {
            line[len++] = (char)c;
        } else {
            overlong = 1;
        }
    }
}
