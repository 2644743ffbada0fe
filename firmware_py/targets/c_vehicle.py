"""The C vehicle shells: vehicle firmware states whose whole step is :file:`firmware_py/c/vehicle.c` (c-f32) or
:file:`firmware_py/c/vehicle_fx32.c` (c-fx32).

For a c-f32 / c-fx32 image ``vehicle.init`` returns a :class:`NativeVehicleState`: its step (:func:`step_vehicle`)
is all of :func:`firmware_py.vehicle.control.step` in one ctypes call (bit-identical actuators and telemetry,
tests/test_native_vehicle.py). c-f32 runs the f32 build (``vf32f_step`` on a ``veh_state_f32``: float scalars
and float32 arrays, telemetry and sensor/actuator buffers included), c-fx32 the integer fx32 build
(:class:`NativeVehicleStateFx`, :func:`step_vehicle_fx`: ``vfx_step`` on a ``veh_state_fx`` of int32 words; the
float sensors become words here, as :func:`~firmware_py.fx_words.fx_from_double` gives them, before the call,
the actuator and telemetry words floats after it, as :func:`firmware_py.vehicle.control.step` does for the
Python "fx" shell). Measured (waypoint mission, loaded 2-core VM): c-f32 2.3 us per step against 25 us for the
Python shell around the same C channels (2026-12-17, best of 25 x 100 ticks); c-fx32 27 us per step, most of it
the host boundary's conversions and float views in numpy (2026-12-18, best of 5 x 200 MISSION ticks). The
parameter-version check stays in Python before the call; commands, reset, parameter pull and mission upload are
the Python code working on the C struct's properties.
"""
from __future__ import annotations

import ctypes

import numpy as np

from ..fx_words import FX_MAX, FX_NAN, fx_to_double
from ..vehicle import control_fx
from ..vehicle.control import VehicleState
from ..vehicle.fx_formats import ACTUATOR_FRAC, F_TIME_S, SENSOR_FRAC
from ..vehicle.layout import ACTUATOR_FIELDS, SENSOR_FIELDS, Mode
from . import c_build
from .c_layout import ABI_VERSION, VEH_SEG_COLS, F32ChannelState, FxChannelState, VehicleCStateF32, VehicleCStateFx

__all__ = ["VehicleCStateFx", "VehicleCStateF32", "NativeVehicleState", "NativeVehicleStateFx", "step_vehicle",
           "step_vehicle_fx", "math_helpers"]

#: the VehicleState attributes that are booleans in the Python shell
_VEH_BOOL = ("wd_resume", "rebuild_pending", "armed", "mission_clock", "failsafe_from_mission", "adapting", "have_z")
#: arrays the C step reads or writes, all in the image's dtype (the build's real type): attribute -> pointer field
_VEH_ARRAYS = {**{k: ("p_" + k, None) for k in ("seg", "sens", "ref", "err", "cmd", "out", "telemetry", "sns_lim")},
               "_sin": ("p_sens_in", None), "_act": ("p_act", None)}
_VEH_CHANNELS = {k: "p_" + k for k in ("crs", "dep", "spd")}
#: (C entry point, struct) per (target, array dtype): the f32 build and the fx32 build (c_build.VEHICLE_STEPS)
_VEH_STEPS = dict(zip((("c-f32", np.float32), ("c-fx32", np.float64)),
                      zip(c_build.VEHICLE_STEPS, (VehicleCStateF32, VehicleCStateFx))))


def _scalar_property(name, conv):
    if conv is None:
        def fget(self):
            return getattr(self._c, name)
    else:
        def fget(self):
            return conv(getattr(self._c, name))

    def fset(self, value):
        setattr(self._c, name, value)
    return property(fget, fset, doc=f"``{name}`` (in the C state)")


def _array_property(name, field, dtype):
    key = "_arr_" + name

    def fget(self):
        return self.__dict__[key]

    def fset(self, a):
        want = self.dtype if dtype is None else dtype
        if not isinstance(a, np.ndarray) or a.dtype != want or not a.flags.c_contiguous or not a.flags.writeable:
            raise TypeError(f"{name}: the C shell needs a writeable C-contiguous {np.dtype(want)} array")
        self.__dict__[key] = a            # keeps the buffer alive while C points into it
        setattr(self._c, field, a.ctypes.data)
    return property(fget, fset, doc=f"``{name}`` array (the C state points into it)")


def _channel_property(name, field):
    key = "_chan_" + name

    def fget(self):
        return self.__dict__[key]

    def fset(self, c):
        if not isinstance(c, self._chan_type):
            raise TypeError(f"{name}: a {self._chan_type.__name__} channel state is needed, got {type(c).__name__}")
        self.__dict__[key] = c
        setattr(self._c, field, ctypes.addressof(c))
    return property(fget, fset, doc=f"``{name}`` channel state (the C state points to it)")


class NativeVehicleState(VehicleState):
    """The vehicle firmware state whose step runs in C (:file:`vehicle.c`) in one ctypes call.

    A :class:`~firmware_py.vehicle.firmware.VehicleState` whose scalar attributes (mode, armed, faults,
    counters, watchdog counts, mission clock, depth-rate memory, pulled parameters) are properties on the
    :class:`VehicleCStateF32` struct (same Python types as the Python shell: ``mode`` a ``Mode``, booleans
    ``bool``), whose arrays (``seg``, ``sens``, ``ref``, ``err``, ``cmd``, ``out``, ``telemetry``,
    ``sns_lim``) and channel states (``crs``, ``dep``, ``spd``) the struct points to (assigning one rebinds
    the pointer: :func:`~firmware_py.vehicle.firmware.apply_params` rebuilding channels keeps working).
    Everything else (commands, reset, parameter pull, mission upload) is the Python code, unchanged.
    """

    def __new__(cls, image, params=None):
        if cls is NativeVehicleState and image.target == "c-fx32":
            cls = NativeVehicleStateFx             # the integer build
        return super().__new__(cls)

    def __init__(self, image, params=None):
        target = image.target
        dt = np.dtype(image.dtype).type
        if (target, dt) not in _VEH_STEPS:
            raise ValueError(f"the C vehicle shell runs c-f32 images (float32 arrays: the f32 build) and c-fx32 "
                             f"images (float64 arrays), not {target!r} with {np.dtype(image.dtype)}")
        lib = c_build.lib()
        name, struct = _VEH_STEPS[(target, dt)]
        self.__dict__["_c"] = struct()
        self._c.abi = ABI_VERSION
        self.__dict__["_chan_type"] = F32ChannelState if target == "c-f32" else FxChannelState
        self.__dict__["dtype"] = image.dtype            # (the array properties check against it)
        self._sin = np.zeros(len(SENSOR_FIELDS), dtype=dt)
        self._act = np.zeros(len(ACTUATOR_FIELDS), dtype=dt)
        self._cstep = getattr(lib, name)
        super().__init__(image, params)
        if self.seg.shape[1] != VEH_SEG_COLS:
            raise ValueError(f"the C vehicle shell reads {VEH_SEG_COLS}-column segment rows, not {self.seg.shape[1]}")
        for c in self.ch.values():
            if len(c.theta) != 3:
                raise ValueError(f"the C vehicle shell's telemetry holds 3 parameters per channel, not {len(c.theta)}")
        self.native_step = step_vehicle


for _n, _ in VehicleCStateF32._fields_:
    if _n in ("abi", "ts", "pad_r") or _n.startswith("p_"):   # abi: the loader's; ts: below; p_*: arrays, channels
        continue
    setattr(NativeVehicleState, _n, _scalar_property(_n, bool if _n in _VEH_BOOL else None))


def _mode_property():
    modes = tuple(Mode)

    def fget(self):
        return modes[self._c.mode]

    def fset(self, value):
        self._c.mode = int(value)
    return property(fget, fset, doc="``mode`` (a Mode; in the C state)")


NativeVehicleState.mode = _mode_property()


def _ts_property():
    def fget(self):
        return self.__dict__["_ts_exact"]

    def fset(self, value):
        self.__dict__["_ts_exact"] = float(value)
        self._c.ts = value                  # the f32 build's struct rounds it to float
    return property(fget, fset, doc="``ts`` (s): the exact tick (the runners step the plant by it); the C state "
                                    "holds it in the build's real type")


NativeVehicleState.ts = _ts_property()
for _n, (_f, _dt) in _VEH_ARRAYS.items():
    setattr(NativeVehicleState, _n, _array_property(_n, _f, _dt))
for _n, _f in _VEH_CHANNELS.items():
    setattr(NativeVehicleState, _n, _channel_property(_n, _f))
del _n, _f, _dt


def step_vehicle(state: NativeVehicleState, sensors, fresh: bool, actuators_out) -> None:
    """:func:`firmware_py.vehicle.control.step` of a :class:`NativeVehicleState` in C (the application layer
    :func:`firmware_py.vehicle.firmware.step` has picked up the parameters; ``sensors`` copied into the state's
    input buffer when ``fresh``, the guarded actuator outputs copied into ``actuators_out``)."""
    c = state._c
    if fresh:
        state._sin[...] = sensors
        state._cstep(c, 1)
    else:
        state._cstep(c, 0)
    actuators_out[...] = state._act


def math_helpers():
    """The C kernels as Python callables (for the tests): {'sinf', 'cosf', 'wrap_pif'}."""
    lib = c_build.lib()
    return {"sinf": lib.fw_sinf, "cosf": lib.fw_cosf, "wrap_pif": lib.veh_wrap_pif}


#: the word arrays of veh_state_fx (inline C arrays: numpy int32 views of the struct; assigning copies into it)
_FX_WORD_ARRAYS = ("sns_lim_q", "sns_jrate_q", "sns_jtol_q", "sens_q", "ref_q", "err_q", "cmd_q", "out_q", "act_q",
                   "telemetry_q", "tel_frac")


class NativeVehicleStateFx(NativeVehicleState):
    """The c-fx32 vehicle state whose step is ``vfx_step`` (:file:`vehicle_fx32.c`, integer only).

    Its scalar attributes that are words or integers (the pulled parameters as words, ``*_q``, mode, counters,
    ...) are properties on the :class:`VehicleCStateFx` struct; its word arrays (``sens_q``, ``ref_q``, ...,
    ``telemetry_q``, ``tel_frac``) numpy int32 views of the struct's inline arrays; ``seg_q`` the int32 table the
    struct points to. The float attributes of the Python shell (``kx``, ``ts``, ``telemetry``, ``sens``, ...) are
    plain Python attributes: the host's views (:func:`firmware_py.vehicle.control.step`'s boundary).
    """

    def __init__(self, image, params=None):
        if image.target != "c-fx32" or np.dtype(image.dtype) != np.float64:
            raise ValueError(f"the C fx32 shell runs c-fx32 images (float64 host views), not {image.target!r}")
        lib = c_build.lib()
        self.__dict__["_c"] = VehicleCStateFx()
        self._c.abi = ABI_VERSION
        self.__dict__["_chan_type"] = FxChannelState
        self.__dict__["dtype"] = image.dtype
        for name in _FX_WORD_ARRAYS:
            self.__dict__["_w_" + name] = np.ctypeslib.as_array(getattr(self._c, name))
        self.__dict__["_sin_q"] = np.zeros(len(SENSOR_FIELDS), dtype=np.int32)
        self.__dict__["_act_q"] = np.zeros(len(ACTUATOR_FIELDS), dtype=np.int32)
        # the buffers' addresses as ctypes values, once (a per-call .ctypes.data leaves objects behind)
        self.__dict__["_sin_addr"] = ctypes.c_void_p(self._sin_q.ctypes.data)
        self.__dict__["_act_addr"] = ctypes.c_void_p(self._act_q.ctypes.data)
        # the host boundary's scratch (step_vehicle_fx: numpy conversions, no allocation)
        self.__dict__["_fbuf"] = np.zeros(len(SENSOR_FIELDS))
        self.__dict__["_nanbuf"] = np.zeros(len(SENSOR_FIELDS), dtype=bool)
        self.__dict__["_nfrac"] = np.zeros(len(self._w_tel_frac), dtype=np.int32)
        self.__dict__["_cstep"] = lib.vfx_step
        VehicleState.__init__(self, image, params)
        if self.seg.shape[1] != VEH_SEG_COLS:
            raise ValueError(f"the C vehicle shell reads {VEH_SEG_COLS}-column segment rows, not {self.seg.shape[1]}")
        for c in self.ch.values():
            if len(c.theta) != 3:
                raise ValueError(f"the C vehicle shell's telemetry holds 3 parameters per channel, not {len(c.theta)}")
        self.native_step = step_vehicle_fx


# the float members of the f32 struct are host-side attributes here (class attributes shadow the f32 properties)
_FX_FIELDS = {n for n, _ in VehicleCStateFx._fields_}
for _n, _ in VehicleCStateF32._fields_:
    if _n not in _FX_FIELDS and not _n.startswith("p_"):
        setattr(NativeVehicleStateFx, _n, None)
for _n in ("seg", "sens", "ref", "err", "cmd", "out", "telemetry", "sns_lim", "_sin", "_act", "ts"):
    setattr(NativeVehicleStateFx, _n, None)
for _n, _ in VehicleCStateFx._fields_:
    if _n in ("abi", "pad_w", "mode") or _n.startswith("p_") or _n in _FX_WORD_ARRAYS:
        continue
    setattr(NativeVehicleStateFx, _n, _scalar_property(_n, bool if _n in _VEH_BOOL else None))


def _word_array_property(name):
    key = "_w_" + name

    def fget(self):
        return self.__dict__[key]

    def fset(self, value):
        self.__dict__[key][...] = value          # copies into the struct (the pick-up and setup assign lists)
    return property(fget, fset, doc=f"``{name}`` words (a view of the C struct's array)")


def _seg_q_property():
    def fget(self):
        return self.__dict__["_seg_q"]

    def fset(self, a):
        if not isinstance(a, np.ndarray) or a.dtype != np.int32 or not a.flags.c_contiguous:
            raise TypeError("seg_q: the C shell needs a C-contiguous int32 array")
        self.__dict__["_seg_q"] = a
        self._c.p_seg_q = a.ctypes.data
    return property(fget, fset, doc="``seg_q`` segment table words (the C state points into it)")


for _n in _FX_WORD_ARRAYS:
    setattr(NativeVehicleStateFx, _n, _word_array_property(_n))
NativeVehicleStateFx.seg_q = _seg_q_property()
NativeVehicleStateFx.mode = _mode_property()
for _n, _f in _VEH_CHANNELS.items():
    setattr(NativeVehicleStateFx, _n, _channel_property(_n, _f))
del _n, _f


_S_FRAC = np.array(SENSOR_FRAC, np.int32)
_BIG = 2.0 ** 40
_S_NFRAC = -_S_FRAC
_A_NFRAC = -np.array(ACTUATOR_FRAC, np.int32)


def step_vehicle_fx(state: NativeVehicleStateFx, sensors, fresh: bool, actuators_out) -> None:
    """:func:`firmware_py.vehicle.control.step` of a :class:`NativeVehicleStateFx` in C: the float sensors as
    words (host boundary: :func:`~firmware_py.fx_words.fx_from_double` element-wise, in numpy), ``vfx_step``, the
    actuator words as floats, the float views (exact: a word's value is a double)."""
    d = state.__dict__
    sq, aq, b = d["_sin_q"], d["_act_q"], d["_fbuf"]
    if fresh:
        # fx_from_double: x 2^f to nearest, ties toward +inf (exact below 2^52; beyond, saturated anyway), saturated;
        # NaN and +-inf: FX_NAN
        bad = d["_nanbuf"]
        np.isfinite(sensors, out=bad)
        np.logical_not(bad, out=bad)
        np.minimum(sensors, _BIG, out=b)            # (beyond every word either way; ldexp cannot overflow;
        np.maximum(b, -_BIG, out=b)                 # ufuncs, not np.clip: its wrapper allocates; NaN propagates)
        for i in control_fx.HOST_ANGLES:            # headings wrapped as on the wire (control_fx.host_angle)
            b[i] = min(max(control_fx.host_angle(float(sensors[i])), -_BIG), _BIG)
        np.ldexp(b, _S_FRAC, out=b)
        np.add(b, 0.5, out=b)
        np.floor(b, out=b)
        np.minimum(b, FX_MAX, out=b)
        np.maximum(b, -FX_MAX, out=b)
        np.copyto(b, FX_NAN, where=bad)
        sq[...] = b
    state._cstep(state._c, d["_sin_addr"], 1 if fresh else 0, d["_act_addr"])
    np.ldexp(aq, _A_NFRAC, out=actuators_out)
    d["_w_act_q"][...] = aq
    np.negative(d["_w_tel_frac"], out=d["_nfrac"])
    np.ldexp(d["_w_telemetry_q"], d["_nfrac"], out=state.telemetry)
    np.ldexp(d["_w_sens_q"], _S_NFRAC, out=state.sens)
    np.ldexp(d["_w_out_q"], _A_NFRAC, out=state.out)
    state.mission_t = fx_to_double(control_fx.time_q(state, state.mission_ticks), F_TIME_S)
    chm = state.chm
    for c in state.ch.values():
        chm.float_views(c)
