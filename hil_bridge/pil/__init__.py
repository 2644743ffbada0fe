"""Processor-in-the-loop: the C firmware as its own process, reached over a serial line on 127.0.0.1.

``toolchain`` finds the ARM cross tools and QEMU, ``build`` cross-builds the firmware for an emulated board,
``qemu`` starts and stops it under QEMU, ``budgets`` turns its budget line and the ELF's sizes into the
issue's budgets (the host executable as the "MCU" is ``host``).
"""
