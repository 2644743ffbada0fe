/* platform.h: the board hooks the firmware node (fw_node.c) uses, and nothing else of the board.
 *
 * One header for every board: the host build (hil_bridge/pil/c/platform_host.c: a TCP socket on 127.0.0.1 stands in for
 * the UART, stderr for the bench lines) and the MCU builds (the board's UART, semihosting, SysTick).
 * The node's waits count idle polls: plat_getc returns -1 after waiting about FW_POLL_MS for a byte (the host
 * waits in poll(); a board without a timer may return at once and define FW_IDLE_POLLS_PER_S to its rate). */
#ifndef HOPFIELD_AUV_PLATFORM_H
#define HOPFIELD_AUV_PLATFORM_H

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
