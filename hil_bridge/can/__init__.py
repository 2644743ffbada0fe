"""CAN layer of the HIL bench: DBC, E2E protection, SecOC-style authentication, codec, bus config, sessions, hub, logs.

The DBC ``auv_hil.dbc`` beside this file is the single source of truth for frames (located through
``__file__``; see :data:`hil_bridge.can.codec.DBC_PATH`).
"""

from .codec import (  # noqa: F401
    ACTUATOR_FIELDS, AUTH_FRAMES, CHANNELS, DBC_PATH, FRAME_SETS, FIRMWARE_RX_GROUPS, GROUP_FIELDS, PLANT_RX_GROUPS, REASONS,
    SENSOR_FIELDS, STATUS_FIELDS, SYNC_FIELDS, THETA_FIELDS, Mode, Reason, Receiver, Transmitter,
    check_frames, firmware_receiver, load_database, monitor_receiver, plant_receiver, quantize)
from .config import BusConfig, resolve_config, socketcan_available  # noqa: F401
from .bus import bus_session  # noqa: F401
from .e2e import crc8_j1850, e2e_crc  # noqa: F401
from .secoc import SecocContext, load_key  # noqa: F401
from .hub import RemoteHub, free_port, port_is_free  # noqa: F401
from .log import CandumpLog, LoggingBus  # noqa: F401
