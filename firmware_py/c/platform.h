/* Board hooks: the only way the firmware reaches the outside (the link, counters, bench output, exit).
 * One header for every board: the host build (platform_host.c) and the emulated Cortex-M (mcu/platform_mcu.c).
 * Interface fixed in issue 14; see firmware_py/c/mcu/README or the module docstring of hil_bridge/pil/qemu.py. */
#ifndef HOPFIELD_PLATFORM_H
#define HOPFIELD_PLATFORM_H
#include <stdint.h>

void     plat_init(void);                          /* clocks, UART, counters */
int      plat_getc(void);                          /* next byte of the link, -1 if none yet (non-blocking) */
void     plat_write(const uint8_t *buf, int len);  /* the link: blocks until every byte is queued */
uint32_t plat_instr(void);                         /* free-running instruction counter (MCU: SysTick under
                                                      QEMU -icount, 32-bit extended); host: 0 */
uint32_t plat_instr_res(void);                     /* its resolution in instructions (MCU 40; host 0) */
uint32_t plat_stack_unused(void);                  /* bytes of the painted stack never written (host: 0) */
uint32_t plat_stack_size(void);                    /* bytes of stack reserved (host: 0) */
void     plat_report(const char *line);            /* one text line to the bench (MCU: semihosting SYS_WRITE0;
                                                      host: stderr); never on the link */
void     plat_exit(int status);                    /* end the program with this status (MCU: semihosting
                                                      SYS_EXIT_EXTENDED) */

#endif
