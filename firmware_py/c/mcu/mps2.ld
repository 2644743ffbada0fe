/* Linker script of the firmware on QEMU's mps2-an385 (Cortex-M3) and mps2-an386 (Cortex-M4F).
 *
 * Memory map of both boards (QEMU hw/arm/mps2.c, FPGA_AN385 family): ZBT SSRAM1, 4 MiB at 0x00000000, is
 * where the vector table and the code go (QEMU loads the ELF there; the core fetches SP and reset vector at
 * 0x0); ZBT SSRAM2&3, 4 MiB at 0x20000000, holds the stack, .data and .bss. We use only what the budgets
 * allow (<= 64 KiB flash, <= 16 KiB RAM are goals, checked in Python from arm-none-eabi-size).
 *
 * The stack sits at the bottom of RAM, below .data/.bss: an overflow runs off the start of RAM (into QEMU's
 * unimplemented "RESERVED 2" region) instead of silently overwriting the firmware's state, and the painted
 * stack's high-water mark shows it (plat_stack_unused() = 0). Its size: __stack_size (bytes, a multiple of
 * 8), default 4 KiB, overridable with -Wl,--defsym=__stack_size=N.
 */
ENTRY(Reset_Handler)

MEMORY
{
  FLASH (rx)  : ORIGIN = 0x00000000, LENGTH = 4M
  RAM   (rwx) : ORIGIN = 0x20000000, LENGTH = 4M
}

__stack_size = DEFINED(__stack_size) ? __stack_size : 0x1000;

SECTIONS
{
  .text :
  {
    KEEP(*(.vectors))
    *(.text .text.*)
    *(.rodata .rodata.*)
    . = ALIGN(4);
  } > FLASH

  /* exception unwinding tables (none expected in C built without -funwind-tables; kept for libgcc) */
  .ARM.exidx : { *(.ARM.exidx* .gnu.linkonce.armexidx.*) } > FLASH

  .stack (NOLOAD) :
  {
    . = ALIGN(8);
    __stack_bottom = .;
    . = . + __stack_size;
    . = ALIGN(8);
    __stack_top = .;
  } > RAM

  .data :
  {
    . = ALIGN(4);
    __data_start = .;
    *(.data .data.*)
    . = ALIGN(4);
    __data_end = .;
  } > RAM AT > FLASH
  __data_load = LOADADDR(.data);

  .bss (NOLOAD) :
  {
    . = ALIGN(4);
    __bss_start = .;
    *(.bss .bss.*)
    *(COMMON)
    . = ALIGN(4);
    __bss_end = .;
  } > RAM

  /DISCARD/ : { *(.ARM.attributes.discard) }
}
