"""The enums of the standalone C firmware's API (``firmware_py/c/fw.h``): image magic and version, builds,
``fw_command`` codes and refusals, ``fw_init`` errors.

A leaf: :mod:`.c_layout` writes them into the committed ``layout.h`` (so ``fw.c``, ``fw_node.c`` and
``mcu/fw_replay.c`` compile without a generated image) and :mod:`firmware_py.design.fw_image` stamps images
with them.
"""
from __future__ import annotations

__all__ = ["FW_MAGIC", "FW_IMAGE_VERSION", "FW_BUILDS", "FW_COMMANDS", "FW_REFUSALS", "FW_ERRORS"]

#: "FWI1" little-endian: the first word of every image
FW_MAGIC = 0x31495746
#: bumped when the image's structure (firmware_py/design/fw_image.py) changes; 2: fw.h independent of the image
#: (the image's RAM storage lives in the generated fw_image.c, fw_state holds no per-image array)
FW_IMAGE_VERSION = 2
#: fw_image.build values FW_BUILD_ID_* (1, 2, ...): the C build (-DFW_BUILD_F32 | -DFW_BUILD_FX32)
FW_BUILDS = ("F32", "FX32")
#: fw_command codes (FW_CMD_*): the subset of firmware.command a vehicle needs without a ground station
FW_COMMANDS = ("arm", "disarm", "mission", "standby", "failsafe_test", "link_conflict", "reset")
#: fw_command results other than 0 (FW_R_*), each one refusal of firmware.command
FW_REFUSALS = ("not_standby", "faults_active", "not_armed", "bad_mode", "not_ready", "unknown")
#: fw_init results other than 0 (FW_E_*)
FW_ERRORS = ("null", "magic", "version", "size", "abi", "build", "crc")
