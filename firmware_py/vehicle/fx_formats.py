"""Fraction lengths of the integer-only fx32 vehicle shell: one per physical quantity, and the sensor and
actuator vectors' formats (a word ``q`` of fraction ``f`` is the value ``q * 2**-f``; :mod:`firmware_py.fx_words`).

The ranges follow from int32 words: a fraction ``f`` holds ``|value| < 2**(31 - f)``. Each is chosen to hold the
DBC's physical range (``hil_bridge/can/auv_hil.dbc``) with margin at a resolution finer than the wire's. A leaf:
imports only :mod:`.layout`, so C generation (``firmware_py/targets/c_layout.py``) and the links may import it.
"""
from __future__ import annotations

from .layout import ACTUATOR_FIELDS, SENSOR_FIELDS

__all__ = ["F_POS_FT", "F_DEPTH_FT", "F_ANGLE_RAD", "F_SPEED_FPS", "F_RATE_RPS", "F_SURFACE_RAD", "F_RPM",
           "F_TIME_S", "F_GAIN", "F_UNIT", "F_SURGE_U", "F_DT_S", "F_TS_HI", "SENSOR_FRAC", "ACTUATOR_FRAC"]

F_POS_FT = 14        # x, y (ft): |x| < 131 072 ft (the wire: 50 000 ft at 0.001 ft); 6.1e-5 ft
F_DEPTH_FT = 20      # z (ft): |z| < 2 048 ft (the wire: -48..1 000 ft at 0.001 ft); 9.5e-7 ft
F_ANGLE_RAD = 28     # phi, theta, psi and angle errors (rad): |a| < 8 rad (wrapped headings: pi); 3.7e-9 rad
F_SPEED_FPS = 24     # u, v, w, z_dot (ft/s): < 128 ft/s (the wire: 50 ft/s at 1e-4); 6.0e-8 ft/s
F_RATE_RPS = 27      # p, q, r, psi_dot (rad/s): < 16 rad/s (the wire: 5 rad/s at 1e-5); 7.5e-9 rad/s
F_SURFACE_RAD = 30   # control surfaces (rad): < 2 rad (the wire: 0.4 rad at 1e-6); 9.3e-10 rad
F_RPM = 20           # shaft (RPM): < 2 048 RPM (the wire: 0..800 RPM at 0.001); 9.5e-7 RPM
F_TIME_S = 14        # mission and boot time (s): < 131 072 s (36 h); 6.1e-5 s
F_GAIN = 24          # path-follower gains (1/s, 1/ft^2, 1/ft): < 128; 6.0e-8
F_UNIT = 30          # sine, cosine and other unit-interval values: |v| <= 1 (< 2); 9.3e-10
F_SURGE_U = 24       # the surge channel's control (RPM / SPD_U_UNIT channel units): < 128; 6.0e-8
F_DT_S = 24          # time since the last accepted frame in the per-tick bounds (s): < 128 s, saturated beyond
F_TS_HI = 40         # the tick Ts as an int64 constant (s): t = ticks Ts with one rounding, no drift; 9.1e-13 s

_SENSOR_F = {"u_fps": F_SPEED_FPS, "v_fps": F_SPEED_FPS, "w_fps": F_SPEED_FPS, "p_rps": F_RATE_RPS,
             "q_rps": F_RATE_RPS, "r_rps": F_RATE_RPS, "x_ft": F_POS_FT, "y_ft": F_POS_FT, "z_ft": F_DEPTH_FT,
             "phi_rad": F_ANGLE_RAD, "theta_rad": F_ANGLE_RAD, "psi_rad": F_ANGLE_RAD, "zdot_fps": F_SPEED_FPS,
             "psidot_rps": F_RATE_RPS}
_ACTUATOR_F = {"stern_rudder_rad": F_SURFACE_RAD, "bow_rudder_rad": F_SURFACE_RAD,
               "stern_planes_rad": F_SURFACE_RAD, "bow_planes_rad": F_SURFACE_RAD, "shaft_rpm": F_RPM}

#: fraction length of each sensor word, :data:`~.layout.SENSOR_FIELDS` order
SENSOR_FRAC = tuple(_SENSOR_F[n] for n in SENSOR_FIELDS)
#: fraction length of each actuator word, :data:`~.layout.ACTUATOR_FIELDS` order
ACTUATOR_FRAC = tuple(_ACTUATOR_F[n] for n in ACTUATOR_FIELDS)
