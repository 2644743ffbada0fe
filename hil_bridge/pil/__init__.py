"""Processor in the loop: the C firmware as a process (host executable, later QEMU) behind a serial line.

- :mod:`~hil_bridge.pil.host`: the host build of the whole firmware (:func:`~hil_bridge.pil.host.build_host`),
  :func:`~hil_bridge.pil.host.start_host` and :class:`~hil_bridge.pil.host.FirmwareProcess`;
- :mod:`~hil_bridge.pil.run`: ``--link pil`` of the mission runner (the firmware process + the plant node over
  :class:`~hil_bridge.links.serial_bus.SerialFrameBus`).
"""
