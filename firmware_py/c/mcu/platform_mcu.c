/* Board hooks (platform.h) of QEMU's mps2-an385 (Cortex-M3) and mps2-an386 (Cortex-M4F).
 *
 * The link is the CMSDK APB UART0 at 0x40004000, polled (QEMU's model holds one received byte and
 * back-pressures the socket behind it, so no byte is lost). Its RX interrupt (IRQ 0) only wakes the core:
 * plat_getc with no byte waits in WFI until a byte or a SysTick wrap (2^24 ticks: 0.67 s of virtual time,
 * which runs at the host's pace while the core sleeps) is pending, then returns the byte or -1; see
 * MCU_WFI_IDLE.
 * Bench output and the exit status go through semihosting (BKPT 0xAB: SYS_WRITE0, SYS_EXIT_EXTENDED), which
 * QEMU serves with -semihosting-config enable=on,target=native.
 *
 * Instruction counter: SysTick on the processor clock (25 MHz on mps2) counts down from 0xFFFFFF; its
 * interrupt counts the wraps, extending it to 32 bits. Under QEMU -icount shift=0 virtual time advances
 * 1 ns per instruction, so one SysTick tick is 1e9 / 25e6 = 40 instructions (the resolution). These are
 * instructions, not cycles; without -icount SysTick follows the host's clock and the count means nothing.
 *
 * Faults: every fault vector lands in mcu_fault (startup.S passes the stacked frame), which reports
 * `fw-fault hardfault cfsr=0x........ hfsr=0x........ pc=0x........` and exits 3.
 */
#include <stdint.h>

#include "../platform.h"
#include "../fw_text.h"

#define REG32(addr) (*(volatile uint32_t *)(addr))

/* CMSDK APB UART0 */
#define UART0_BASE 0x40004000u
#define UART_DATA REG32(UART0_BASE + 0x00u)
#define UART_STATE REG32(UART0_BASE + 0x04u)
#define UART_CTRL REG32(UART0_BASE + 0x08u)
#define UART_BAUDDIV REG32(UART0_BASE + 0x10u)
#define UART_STATE_TXFULL 0x1u
#define UART_STATE_RXFULL 0x2u
#define UART_CTRL_TXEN 0x1u
#define UART_CTRL_RXEN 0x2u
/* the smallest divider the CMSDK UART accepts (QEMU logs a guest error below 16); QEMU does not pace bytes */
#define UART_BAUDDIV_MIN 16u

/* UART0's RX interrupt, used only to wake the core from WFI in plat_getc */
#define UART_INTSTATUS REG32(UART0_BASE + 0x0Cu)
#define UART_CTRL_RXINTEN 0x8u
#define UART_INT_RX 0x2u
#define NVIC_ISER0 REG32(0xE000E100u)
#define NVIC_ICPR0 REG32(0xE000E280u)
#define UART0_RX_IRQ 0u

/* plat_getc with nothing received sleeps (WFI) until the next byte or SysTick wrap instead of returning at
 * once: an idle guest then costs QEMU no host CPU (a polling one kept a host core busy: 0.4 of a core measured
 * on this loaded machine, all of one on an idle one), which a lockstep PIL run on 2 cores takes from the
 * plant. It is also faster: QEMU's CMSDK UART model does not tell its chardev when the guest has taken a byte,
 * so the next byte waits until QEMU's main loop wakes for another reason, and a halted core is one (measured:
 * 59 against 33 round trips/s of 150 bytes each way, medians of 4, load ~6). -DMCU_WFI_IDLE=0: pure polling. */
#ifndef MCU_WFI_IDLE
#define MCU_WFI_IDLE 1
#endif

/* SysTick and the System Control Block */
#define SYST_CSR REG32(0xE000E010u)
#define SYST_RVR REG32(0xE000E014u)
#define SYST_CVR REG32(0xE000E018u)
#define SYST_CSR_ENABLE 0x1u
#define SYST_CSR_TICKINT 0x2u
#define SYST_CSR_CLKSOURCE 0x4u /* processor clock */
/* the 24-bit counter's full period; a test build sets a short one to exercise the 32-bit extension */
#ifndef MCU_SYSTICK_RELOAD
#define MCU_SYSTICK_RELOAD 0x00FFFFFFu
#endif
#define SYST_RELOAD ((uint32_t)(MCU_SYSTICK_RELOAD))
#define SCB_CFSR REG32(0xE000ED28u)
#define SCB_HFSR REG32(0xE000ED2Cu)

/* mps2 SYSCLK (QEMU hw/arm/mps2.c) and -icount shift=0 (1 ns per instruction) */
#define MCU_SYSCLK_HZ 25000000u
#define MCU_INSTR_PER_S 1000000000u
#define MCU_INSTR_PER_TICK (MCU_INSTR_PER_S / MCU_SYSCLK_HZ)

/* the stack paint of startup.S */
#define STACK_PAINT 0xC5C5C5C5u

/* semihosting operations (Arm semihosting v2) */
#define SYS_WRITE0 0x04
#define SYS_EXIT 0x18
#define SYS_EXIT_EXTENDED 0x20
#define ADP_STOPPED_APPLICATION_EXIT 0x20026u
#define ADP_STOPPED_RUNTIME_ERROR_UNKNOWN 0x20023u

#define REPORT_MAX 256

extern uint32_t __stack_bottom[];
extern uint32_t __stack_top[];

void SysTick_Handler(void);
void mcu_fault(const uint32_t *frame, uint32_t ipsr);

static volatile uint32_t systick_wraps;
static char report_buf[REPORT_MAX + 2];

static int semihost(int op, const void *arg)
{
    register int r0 __asm__("r0") = op;
    register const void *r1 __asm__("r1") = arg;
    __asm__ volatile("bkpt 0xAB" : "+r"(r0) : "r"(r1) : "memory");
    return r0;
}

void UART0RX_Handler(void);
/* not expected to run (plat_getc acknowledges the interrupt before unmasking); acknowledges it if it does */
void UART0RX_Handler(void)
{
    UART_INTSTATUS = UART_INT_RX;
    NVIC_ICPR0 = 1u << UART0_RX_IRQ;
}

void plat_init(void)
{
    UART_BAUDDIV = UART_BAUDDIV_MIN;
    UART_CTRL = UART_CTRL_TXEN | UART_CTRL_RXEN;
#if MCU_WFI_IDLE
    NVIC_ISER0 = 1u << UART0_RX_IRQ; /* enabled, so its pending state wakes WFI; never taken (below) */
#endif
    systick_wraps = 0u;
    SYST_RVR = SYST_RELOAD;
    SYST_CVR = 0u; /* any write clears it: the count starts at the reload value */
    SYST_CSR = SYST_CSR_ENABLE | SYST_CSR_TICKINT | SYST_CSR_CLKSOURCE;
}

int plat_getc(void)
{
    if (UART_STATE & UART_STATE_RXFULL)
        return (int)(UART_DATA & 0xFFu);
#if MCU_WFI_IDLE
    /* interrupts masked: a byte arriving between the check and WFI leaves the interrupt pending, which ends
     * WFI at once. The RX interrupt is enabled only while waiting, and acknowledged before unmasking, so no
     * handler runs for it and a byte arriving during a step adds no instruction to the step's count. */
    __asm__ volatile("cpsid i" ::: "memory");
    UART_CTRL = UART_CTRL_TXEN | UART_CTRL_RXEN | UART_CTRL_RXINTEN;
    if (!(UART_STATE & UART_STATE_RXFULL))
        __asm__ volatile("wfi" ::: "memory");
    UART_CTRL = UART_CTRL_TXEN | UART_CTRL_RXEN;
    UART_INTSTATUS = UART_INT_RX;
    NVIC_ICPR0 = 1u << UART0_RX_IRQ;
    __asm__ volatile("cpsie i" ::: "memory"); /* a SysTick wrap that ended WFI is counted here */
    if (UART_STATE & UART_STATE_RXFULL)
        return (int)(UART_DATA & 0xFFu);
#endif
    return -1;
}

void plat_write(const uint8_t *buf, int len)
{
    for (int i = 0; i < len; i++) {
        while (UART_STATE & UART_STATE_TXFULL) {
        }
        UART_DATA = buf[i];
    }
}

void SysTick_Handler(void)
{
    systick_wraps = systick_wraps + 1u;
}

uint32_t plat_instr(void)
{
    uint32_t hi, cvr;
    do { /* a wrap between the two reads re-reads (the interrupt is taken at once: interrupts are on) */
        hi = systick_wraps;
        cvr = SYST_CVR;
    } while (hi != systick_wraps);
    /* ticks modulo 2^32, times 40: instructions modulo 2^32 (differences of two reads stay exact) */
    uint32_t ticks = hi * (SYST_RELOAD + 1u) + (SYST_RELOAD - cvr);
    return ticks * MCU_INSTR_PER_TICK;
}

uint32_t plat_instr_res(void)
{
    return MCU_INSTR_PER_TICK;
}

uint32_t plat_stack_unused(void)
{
    const volatile uint32_t *p = __stack_bottom;
    while (p < __stack_top && *p == STACK_PAINT)
        p++;
    return (uint32_t)((uintptr_t)p - (uintptr_t)__stack_bottom);
}

uint32_t plat_stack_size(void)
{
    return (uint32_t)((uintptr_t)__stack_top - (uintptr_t)__stack_bottom);
}

void plat_report(const char *line)
{
    int n = 0;
    while (n < REPORT_MAX && line[n] != '\0') {
        report_buf[n] = line[n];
        n++;
    }
    report_buf[n] = '\n';
    report_buf[n + 1] = '\0';
    (void)semihost(SYS_WRITE0, report_buf);
}

void plat_exit(int status)
{
    uint32_t block[2] = {ADP_STOPPED_APPLICATION_EXIT, (uint32_t)status};
    (void)semihost(SYS_EXIT_EXTENDED, block);
    /* a host without SYS_EXIT_EXTENDED: SYS_EXIT can say only success or failure */
    (void)semihost(SYS_EXIT, (const void *)(uintptr_t)(status == 0 ? ADP_STOPPED_APPLICATION_EXIT
                                                                    : ADP_STOPPED_RUNTIME_ERROR_UNKNOWN));
    for (;;) {
    }
}



/* The fault line of every fault vector (exception number in IPSR); CFSR/HFSR say which fault and why,
 * the stacked PC where. */
void mcu_fault(const uint32_t *frame, uint32_t ipsr)
{
    static const char *const kinds[] = {"thread", "reset", "nmi", "hardfault", "memmanage", "busfault",
                                        "usagefault"};
    char line[96];
    char *p = fwt_str(line, "fw-fault ");
    uint32_t exc = ipsr & 0x1FFu;
    if (exc < sizeof kinds / sizeof kinds[0]) {
        p = fwt_str(p, kinds[exc]);
    } else {
        p = fwt_str(p, "exception");
        p = fwt_hex32(p, exc);
    }
    p = fwt_str(p, " cfsr=");
    p = fwt_hex32(p, SCB_CFSR);
    p = fwt_str(p, " hfsr=");
    p = fwt_hex32(p, SCB_HFSR);
    p = fwt_str(p, " pc=");
    p = fwt_hex32(p, frame[6]); /* stacked frame: r0 r1 r2 r3 r12 lr pc xpsr */
    *p = '\0';
    plat_report(line);
    plat_exit(3);
}
