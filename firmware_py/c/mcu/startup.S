/* Startup of the firmware on mps2-an385 (Cortex-M3) and mps2-an386 (Cortex-M4F): the vector table at
 * 0x00000000 and the reset handler. Written in assembly so nothing runs on the stack before it is painted,
 * and no compiler can turn the copy loops into calls to memcpy/memset.
 *
 * Reset_Handler: copy .data from its load address in flash, clear .bss, paint the whole stack with
 * STACK_PAINT (plat_stack_unused() later counts the words still holding it), enable the FPU (CPACR bits
 * 20-23, full access to CP10/CP11) on an FPU build only (__ARM_FP: -mfloat-abi=hard), call main, and end
 * with its return value through plat_exit (semihosting) should main ever return.
 */
    .syntax unified
    .thumb

    .equ STACK_PAINT, 0xC5C5C5C5
    .equ CPACR, 0xE000ED88

    .section .vectors, "a", %progbits
    .align 2
    .global __vectors
__vectors:
    .word __stack_top            /* 0: initial SP */
    .word Reset_Handler          /* 1: reset */
    .word NMI_Handler            /* 2: NMI */
    .word HardFault_Handler      /* 3: HardFault */
    .word MemManage_Handler      /* 4: MemManage */
    .word BusFault_Handler       /* 5: BusFault */
    .word UsageFault_Handler     /* 6: UsageFault */
    .word 0, 0, 0, 0             /* 7-10: reserved */
    .word Default_Handler        /* 11: SVCall */
    .word Default_Handler        /* 12: DebugMonitor */
    .word 0                      /* 13: reserved */
    .word Default_Handler        /* 14: PendSV */
    .word SysTick_Handler        /* 15: SysTick */
    .word UART0RX_Handler        /* 16: IRQ 0, UART0 RX (used only to wake the core from WFI) */
    .rept 31                     /* 17..47: the other external IRQs of the AN385 family: none enabled */
    .word Default_Handler
    .endr

    .text
    .align 2
    .global Reset_Handler
    .type Reset_Handler, %function
    .thumb_func
Reset_Handler:
    cpsid i                      /* nothing preempts the start-up */
    /* .data: copy from flash */
    ldr r0, =__data_load
    ldr r1, =__data_start
    ldr r2, =__data_end
1:  cmp r1, r2
    bhs 2f
    ldr r3, [r0], #4
    str r3, [r1], #4
    b 1b
2:  /* .bss: clear */
    ldr r1, =__bss_start
    ldr r2, =__bss_end
    movs r3, #0
3:  cmp r1, r2
    bhs 4f
    str r3, [r1], #4
    b 3b
4:  /* the stack: paint it whole (nothing is on it yet) */
    ldr r1, =__stack_bottom
    ldr r2, =__stack_top
    ldr r3, =STACK_PAINT
5:  cmp r1, r2
    bhs 6f
    str r3, [r1], #4
    b 5b
6:
#ifdef __ARM_FP
    /* the FPU: CP10 and CP11 full access, before any float instruction (main may use s-registers) */
    ldr r0, =CPACR
    ldr r1, [r0]
    orr r1, r1, #(0xF << 20)
    str r1, [r0]
    dsb
    isb
#endif
    cpsie i
    bl main
    bl plat_exit                 /* main's return value is already in r0 */
7:  b 7b
    .size Reset_Handler, . - Reset_Handler

    /* The fault handlers: pass the stacked exception frame (MSP or PSP, by EXC_RETURN bit 2) and the
     * exception number to mcu_fault (platform_mcu.c), which reports the fault line and exits 3. */
    .global NMI_Handler
    .global HardFault_Handler
    .global MemManage_Handler
    .global BusFault_Handler
    .global UsageFault_Handler
    .global Default_Handler
    .type HardFault_Handler, %function
    .thumb_func
NMI_Handler:
    .thumb_func
HardFault_Handler:
    .thumb_func
MemManage_Handler:
    .thumb_func
BusFault_Handler:
    .thumb_func
UsageFault_Handler:
    .thumb_func
Default_Handler:
    tst lr, #4
    ite eq
    mrseq r0, msp
    mrsne r0, psp
    mrs r1, ipsr
    b mcu_fault
    .size HardFault_Handler, . - HardFault_Handler

    .weak UART0RX_Handler
    .thumb_set UART0RX_Handler, Default_Handler

    .pool
