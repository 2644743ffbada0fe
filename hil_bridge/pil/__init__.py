"""Processor in the loop: the C firmware as its own process, reached over a serial line on 127.0.0.1.

- :mod:`~hil_bridge.pil.toolchain` finds the ARM cross tools and QEMU (a missing one: one line naming the
  Debian package);
- :mod:`~hil_bridge.pil.build` cross-builds the firmware for an emulated board (ELF, map, sizes);
- :mod:`~hil_bridge.pil.qemu` starts and stops it under QEMU (:func:`~hil_bridge.pil.qemu.start_qemu`);
- :mod:`~hil_bridge.pil.host` the host build of the whole firmware (:func:`~hil_bridge.pil.host.build_host`,
  :func:`~hil_bridge.pil.host.start_host`, :class:`~hil_bridge.pil.host.FirmwareProcess`);
- :mod:`~hil_bridge.pil.budgets` turns the firmware's budget line and the ELF's sizes into the budgets;
- :mod:`~hil_bridge.pil.run`: ``--link pil`` of the mission runner (the firmware process + the plant node over
  :class:`~hil_bridge.links.serial_bus.SerialFrameBus`).
"""
