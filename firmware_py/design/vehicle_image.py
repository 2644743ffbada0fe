"""Vehicle firmware image: three DAC channel images, the mission segment table and the parameter snapshot.

Design time (scipy allowed). Each channel is N = 1, M = 0 (thesis ch. IV.D.2.c) with a Butterworth
reference model and observer (``*_REF_BW``, ``*_OBS_BW``; thesis 0.2 and 0.8 rad/s), the weight-filter pole
``*_ALPHA`` (AUVPATH1.M: 1 rad/s), Hopfield gain ``*_LAMBDA``, linear neuron, and theta0 from the initial
first-order model via the Diophantine solution (FIND_HK.M). The g_p bound keeps |g_p| >= ``*_BETA`` |g_p_hat|
with g_p_hat = 1/r1 of the model (AUVPATH1.M: beta = 1/5; negative g_p for the course channel, whose
rudder gain is negative). Actuator limits are the channel output limits; ``ADP_SAT_FREEZE`` sets the
channels' ``sat_freeze``.

Channels and units: course: rudder (rad) -> psi_dot (rad/s); depth: planes (rad) -> z_dot (ft/s); surge:
shaft (RPM, absolute) -> u (ft/s, absolute; the surge fit passes through the origin: u = 0.00458 n).

Targets: the float ones (``f64``, ``f32``, ``c-f32``; fixed point and analog derive from f64 with ranges,
:mod:`.target_image`). The network is implicit (backward Euler, A-stable for any lambda |eig T|) by
default; the exact (matrix-exponential) step is f64 only.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..params import ParamTable
from ..targets.registry import TARGETS, get_target, target_names
from .image import ChannelSpec, build_image
from .target_image import build_target_image

__all__ = ["VehicleImage", "build_vehicle_image", "build_channel_image", "channel_spec", "THESIS_MODELS",
           "CHANNELS", "CHANNEL_PREFIX"]

CHANNELS = ("course", "depth", "surge")
CHANNEL_PREFIX = {"course": "CRS", "depth": "DEP", "surge": "SPD"}
#: thesis first-order fits at 2 ft/s (eq. 4-14, 4-16, 4-18), used when no identified models are given
THESIS_MODELS = {
    "course": ((-0.1672,), (1.0, 0.499)),
    "depth": ((0.1832,), (1.0, 0.08809)),
    "surge": ((0.0007173,), (1.0, 0.1566)),
}


@dataclass(frozen=True, eq=False)
class VehicleImage:
    """Everything the vehicle firmware's ``init`` needs (treat as read-only).

    Attributes
    ----------
    ts_s : float
    target : str
    dtype : numpy dtype class of the firmware's arrays
    channels : dict
        {"course"|"depth"|"surge": ChannelImage}
    models : dict
        The initial first-order models {channel: (num, den)} used for theta0 and the g_p bounds.
    mission_kind : int
        0 schedule, 1 waypoints.
    segments : numpy.ndarray
        (n, 8) segment table (see :mod:`firmware_py.guidance.reference`).
    param_values : numpy.ndarray
        Snapshot of the parameter table the image was built from.
    param_version : int
        The table's version at build time.
    params : ParamTable
        The live table (the firmware watches its ``version``).
    """

    ts_s: float
    target: str
    dtype: type
    channels: dict
    models: dict
    mission_kind: int
    segments: np.ndarray
    param_values: np.ndarray
    param_version: int
    params: ParamTable = field(repr=False)


def channel_spec(params: ParamTable, channel: str, model, ts_s: float, target="f64") -> ChannelSpec:
    """The :class:`ChannelSpec` of one vehicle channel from the parameter table (``target``: a Python float one)."""
    if channel not in CHANNEL_PREFIX:
        raise ValueError(f"channel must be one of {', '.join(CHANNELS)}, not {channel!r}")
    if str(target) not in _PY_FLOAT:
        raise ValueError(f"target must be one of {', '.join(_PY_FLOAT)}, not {target!r}")
    pre = CHANNEL_PREFIX[channel]
    g = params.get
    num, den = model
    if channel == "surge":
        u_min, u_max = g("ACT_RPM_MIN"), g("ACT_RPM_MAX")
        if not u_min < u_max:
            raise ValueError(f"ACT_RPM_MIN {u_min:g} must be below ACT_RPM_MAX {u_max:g}")
        # the channel works in units of SPD_U_UNIT RPM: u_ch = rpm / unit, so the plant gain is b * unit
        unit = g("SPD_U_UNIT")
        u_min, u_max = u_min / unit, u_max / unit
        num = tuple(float(v) * unit for v in np.atleast_1d(num))
    else:
        u_min, u_max = -g("ACT_SURF_MAX"), g("ACT_SURF_MAX")
    # one algorithm on every target: the implicit (backward-Euler) network by default, A-stable for any
    # lambda |T| Ts and division-only (fixed-point friendly); exact (expm) as the float64 option
    integ = ("exact", 1) if int(g("ADP_INTEGRATOR")) == 0 else ("implicit", int(g("ADP_SUBSTEPS")))
    return ChannelSpec(
        n_order=1, m_zeros=0, ref_bw_rad_s=g(pre + "_REF_BW"), obs_bw_rad_s=g(pre + "_OBS_BW"),
        alpha_rad_s=g(pre + "_ALPHA"), lam=g(pre + "_LAMBDA"), neuron="linear", integrator=integ[0],
        substeps=integ[1], ts_s=float(ts_s), model_num=tuple(float(v) for v in num),
        model_den=tuple(float(v) for v in den), gp_beta=g(pre + "_BETA"), u_min=u_min, u_max=u_max,
        sat_freeze=bool(g("ADP_SAT_FREEZE") >= 0.5), y_hold="foh")


#: the Python float targets: every float target (a C build too) is designed as the one of its dtype
_PY_FLOAT = target_names(kind="float", native=False)


def _float_base(target):
    """The Python float Target of a float target's dtype (c-f32 -> f32); ValueError for fixed point and analog."""
    t = get_target(target)
    if not t.is_float:
        raise ValueError(f"a {t} channel image is not designed from parameters alone: its formats come from a "
                         "range-analysis run of the f64 image (build_target_image with ranges)")
    return next(TARGETS[n] for n in _PY_FLOAT if TARGETS[n].dtype is t.dtype)


def build_channel_image(params: ParamTable, channel: str, model, ts_s: float, target="f64"):
    """Build one channel's image (used again by ``apply_params`` when a rebuild parameter changed).

    ``target`` (a name or Target) is a float target (f64, f32) or its C build (c-f32: the f32 design as a
    c-f32 target image).
    """
    t = get_target(target)
    base = _float_base(t)
    img = build_image(channel_spec(params, channel, model, ts_s, base))
    return img if t == base else build_target_image(img, t)


def _check_models(models) -> dict:
    out = {}
    for ch in CHANNELS:
        if ch not in models:
            raise ValueError(f"initial models need a {ch!r} entry (num, den)")
        num, den = models[ch]
        num = tuple(float(v) for v in np.atleast_1d(num))
        den = tuple(float(v) for v in np.atleast_1d(den))
        if len(num) != 1 or len(den) != 2 or not all(math.isfinite(v) for v in num + den) or num[0] == 0.0:
            raise ValueError(f"{ch} model must be first order b/(s + a) with finite b != 0, got {num}/{den}")
        out[ch] = (num, den)
    return out


def build_vehicle_image(params: ParamTable, mission, ts_s: float, target="f64", models=None) -> VehicleImage:
    """Design the vehicle firmware image.

    Parameters
    ----------
    params : ParamTable
        Current parameters (the firmware keeps watching this table's ``version``).
    mission : firmware_py.vehicle.mission.MissionStore
        Validated mission.
    ts_s : float
        Firmware step (s).
    target : str or Target
        A float target: "f64", "f32" or "c-f32".
    models : dict, optional
        {channel: (num, den)} first-order initial models; default :data:`THESIS_MODELS`.

    Raises
    ------
    ValueError
        Bad target, sample time, models or mission (``DesignError`` is a ValueError too).
    """
    from ..guidance.reference import build_segments

    if not (isinstance(ts_s, (int, float)) and math.isfinite(ts_s) and 0 < ts_s <= 1.0):
        raise ValueError(f"firmware step must be in (0, 1] s, got {ts_s!r}")
    target = get_target(target)
    dtype = _float_base(target).dtype
    models = _check_models(THESIS_MODELS if models is None else models)
    chans = {ch: build_channel_image(params, ch, models[ch], ts_s, target) for ch in CHANNELS}
    seg = build_segments(mission.kind, mission.items, mission.start)
    seg.flags.writeable = False
    vals = params.values.copy()
    vals.flags.writeable = False
    return VehicleImage(ts_s=float(ts_s), target=target.name, dtype=dtype, channels=chans, models=models,
                        mission_kind=int(mission.kind), segments=seg, param_values=vals,
                        param_version=int(params.version), params=params)
