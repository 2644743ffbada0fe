"""The c-f32 and c-fx32 channel step code: C (``firmware_py/c/channel_f32.c``, ``channel_fx32.c``) through ctypes.

``c-f32`` is the ``f32`` target's algorithm and arithmetic (single precision only: float32 arrays and scalars,
double-word T and C, implicit Hopfield network with a linear neuron solved in float, g_p bound, sat-freeze;
``cf32_step`` takes and returns C floats) operation by operation, for the per-tick cost of
an MCU instead of ~80 numpy calls; other configurations (RLS, the exact/Euler/RK4/RKF45 networks, non-linear
neurons) are a ValueError at init. ``c-fx32`` runs the integer kernels of the Python fixed-point channel built
for the same image (:func:`firmware_py.targets.fixed.init`), bit for bit.

The states are the ctypes mirrors of :mod:`.c_layout`: the scalar outputs and counters the vehicle reads are
their fields (writing ``state.u`` writes the C state), ``theta`` a numpy view, ``overflow`` a
:class:`fixedpoint.OverflowCounters` (always zero for c-f32: IEEE floats do not saturate).
"""
from __future__ import annotations

import ctypes
import math
from types import SimpleNamespace

import numpy as np

from fixedpoint import OverflowCounters

from ..dac.channel import FAULT_INPUT, FAULT_OUTPUT, _split
from ..fx_words import FX_NAN
from . import c_build, fixed
from .c_layout import ABI_VERSION, FX_OFF, F32ChannelState, FxChannelState
from .float_channel import SIGNALS
from .registry import target_names

__all__ = ["NATIVE_TARGETS", "channel_module", "F32ChannelState", "init_f32", "reset_f32", "step_f32",
           "FxChannelState", "init_fx32", "reset_fx32", "step_fx32", "step_q_fx32", "set_u_q_fx32", "float_views_fx32",
           "FAULT_INPUT", "FAULT_OUTPUT"]

#: targets this module provides
NATIVE_TARGETS = target_names(native=True)
#: the f32 state's array pointers (p_<name>), in cf32_layout's order
_PTRS = tuple(f[2:] for f, _ in F32ChannelState._fields_ if f.startswith("p_"))
#: the C entry points, bound by _load (step_* call them with no lookup)
_STEP_F32 = _STEP_FX = _RESET_F32 = _RESET_FX = _SET_U_FX = None


def _load():
    global _STEP_F32, _STEP_FX, _RESET_F32, _RESET_FX, _SET_U_FX
    lib = c_build.lib()
    _STEP_F32, _STEP_FX, _RESET_F32, _RESET_FX = lib.cf32_step, lib.cfx_step_q, lib.cf32_reset, lib.cfx_reset
    _SET_U_FX = lib.cfx_set_u_q
    return lib


def _channel_image(image):
    return getattr(image, "channel", image)


def _check_supported(im) -> None:
    spec = im.spec
    if spec.estimator != "hopfield":
        raise ValueError(f"c-f32 implements the Hopfield estimator only, not {spec.estimator!r}")
    if spec.integrator != "implicit":
        raise ValueError(f"c-f32 implements the implicit Hopfield integrator only (the vehicle default, "
                         f"ADP_INTEGRATOR 1), not {spec.integrator!r}")
    if spec.neuron != "linear":
        raise ValueError(f"c-f32 implements the linear neuron only, not {spec.neuron!r}")
    if int(spec.substeps) < 1 or int(spec.tc_hold_ticks) < 1:
        raise ValueError("c-f32 needs substeps >= 1 and tc_hold_ticks >= 1")
    if im.n_params != 2 * im.n_order + 1:
        raise ValueError(f"c-f32 expects 2 n + 1 parameters, got {im.n_params} for n = {im.n_order}")


def init_f32(image) -> F32ChannelState:
    """Allocate a c-f32 channel for ``image`` (TargetImage of target 'c-f32', or a ChannelImage).

    Raises
    ------
    ValueError
        A configuration the C code does not implement (see :func:`_check_supported`).
    NativeBuildError
        The C code cannot be built.
    """
    im = _channel_image(image)
    _check_supported(im)
    lib = _load()
    spec = im.spec
    st = F32ChannelState()
    st.abi = ABI_VERSION
    n, nf, npar = im.n_order, im.n_filter, im.n_params
    st.n, st.nf, st.npar, st.nm = n, nf, npar, int(im.m_phi.shape[0])
    st.tc_hold = int(spec.tc_hold_ticks)
    st.sat_freeze = 1 if spec.sat_freeze else 0
    st.gp_bound_on = 1 if im.gp_bound_on else 0
    st.substeps = int(spec.substeps)
    f32 = np.float32               # every scalar member is a float: rounded as the Python f32 channel rounds it
    st.u_min, st.u_max = float(f32(spec.u_min)), float(f32(spec.u_max))
    st.gp_min_abs, st.gp_sign = float(f32(im.gp_min_abs)), float(f32(im.gp_sign))
    st.pstar0 = float(f32(im.pstar0))
    decay = f32(im.tc_decay)
    st.tc_decay = float(decay)
    st.tc_gain = float(f32(im.tc_gain))
    dh, dl = _split(decay)          # Dekker's split with 4097, as the f32 target's double-word filter
    st.decay_hi, st.decay_lo = float(dh), float(dl)
    st.h = float(f32(float(spec.ts_s) / int(spec.substeps)))
    st.lam = float(f32(spec.lam))
    size = lib.cf32_layout(st, None)
    buf = np.zeros(size, dtype=np.float32)
    lib.cf32_layout(st, buf.ctypes.data)
    base = buf.ctypes.data
    shapes = {"f_phi": (nf, nf), "q_phi": (n, n), "m_phi": (st.nm, st.nm), "t_used": (npar, npar),
              "chol": (npar, npar)}
    names = list(_PTRS)
    addrs = [getattr(st, "p_" + k) for k in names] + [base + 4 * size]
    arrays = {}
    for i, k in enumerate(names):
        off, cnt = (addrs[i] - base) // 4, (addrs[i + 1] - addrs[i]) // 4
        view = buf[off:off + cnt]
        arrays[k] = view.reshape(shapes[k]) if k in shapes else view
    for k in ("f_phi", "f_gy_prev", "f_gy_now", "f_gu", "q_phi", "q_gy_prev", "q_gy_now", "q_gu", "m_phi", "m_g"):
        arrays[k][...] = np.asarray(getattr(im, k), dtype=np.float64).reshape(arrays[k].shape)
    arrays["q_coef"][...] = np.asarray(im.q, dtype=np.float64).ravel()
    arrays["theta0"][...] = np.asarray(im.theta0, dtype=np.float64)
    st.buf = buf
    st.arrays = arrays
    st.theta = arrays["theta"]
    st.image = image
    st.target = "c-f32"
    st.overflow = OverflowCounters(SIGNALS)
    st._ptr = ctypes.pointer(st)
    reset_f32(st)
    return st


def reset_f32(state: F32ChannelState) -> None:
    """Filters, T, C zero; theta = theta0; outputs and counters cleared (the reference reset)."""
    _RESET_F32(state._ptr)
    state.overflow.reset()



def step_f32(state: F32ChannelState, y: float, v: float, adapt: bool = True) -> float:
    """One channel step in C (see :func:`firmware_py.dac.channel.step`); y and v go in as C floats (rounded; one
    that rounds to +-inf is rejected like a NaN), the saturated control comes back as a float32 value."""
    return _STEP_F32(state, y, v, adapt)      # a Structure for a POINTER argtype: passed by reference, fastest


def _fin_data(fin):
    return [fin.r, fin.l, fin.half, np.broadcast_to(fin.pre_lo, fin.r.shape), np.broadcast_to(fin.pre_hi, fin.r.shape)]


def _kernel_data(k):
    """int64 parameter block of a MatVec or Terms kernel (the layout channel_fx32.c reads)."""
    if hasattr(k, "acc") and isinstance(k.sh, np.ndarray):          # MatVec
        parts = [k.sh, k.half] + _fin_data(k.fin)
    else:                                                           # Terms
        parts = []
        for sh, half in zip(k.sh, k.half):
            parts += [sh, half]
        parts += _fin_data(k.fin)
    return np.concatenate([np.ravel(np.asarray(a, np.int64)) for a in parts]), bool(k.fin.any_l)


def init_fx32(image) -> FxChannelState:
    """Allocate a c-fx32 channel for a TargetImage built by ``build_target_image(ch, 'c-fx32', ranges)``.

    The integer kernels' shifts and bounds are taken from the Python fixed-point channel built for the same
    image (:func:`firmware_py.targets.fixed.init`), so both run the same plan.

    Raises
    ------
    ValueError
        Not a fixed-point image, a word other than 32 bits, an integrator other than implicit, a
        saturation neuron.
    """
    if getattr(image, "kind", None) != "fixed":
        raise ValueError("c-fx32 needs a TargetImage built by build_target_image(..., 'c-fx32', ranges)")
    if image.word_bits != 32:
        raise ValueError(f"c-fx32 runs 32-bit words, not {image.word_bits}")
    if image.integrator != "implicit":
        raise ValueError(f"c-fx32 implements the implicit Hopfield integrator only, not {image.integrator!r}")
    ref = fixed.init(image)
    if ref.saturating:
        raise ValueError("c-fx32 implements the linear neuron only (no saturation neuron)")
    _load()
    st = FxChannelState()
    st.abi = ABI_VERSION
    n, nf, npar, nm = ref.n, ref.nf, ref.npar, ref.nm
    st.n, st.nf, st.npar, st.nm = n, nf, npar, nm
    st.tc_hold, st.substeps = ref.tc_hold, ref.substeps
    st.sat_freeze, st.gp_bound_on = int(ref.sat_freeze), int(ref.gp_bound_on)
    st.hi_w, st.lo_w = ref.hi_w, ref.lo_w
    st.u_lo, st.u_hi, st.gp_min, st.gp_sign = ref.u_lo, ref.u_hi, ref.gp_min, ref.gp_sign
    st.hl_raw, st.hl_frac = ref.hl_raw, ref.hl_frac
    qs = (ref.q_y, ref.q_v, ref.q_u)
    for i, q in enumerate(qs):      # the word interface rescales as these quantizers: nearest, saturate at the word
        if q.rounding.name != "NEAREST" or q.overflow.name != "SATURATE" or (q.lo, q.hi) != (ref.lo_w, ref.hi_w):
            raise ValueError("c-fx32 quantizes inputs with nearest rounding and saturation at the word only")
    st.f_y, st.f_v, st.f_u, st.f_ym = ref.f_y, ref.f_v, ref.f_u, ref.f_ym
    st.u0_q = ref.u_q                # u's reset value as fixed.reset quantized it
    blocks = {
        "AY": ref.Ay, "AU": ref.Au, "AQY": ref.Aqy, "AQU": ref.Aqu, "AM": ref.Am, "QC": ref.qc,
        "CONSTS": np.concatenate([ref.decay, ref.gain, ref.ngain, ref.pstar0]), "THETA0": ref.theta0_raw,
        "FM": ref.fM, "FE": ref.fE, "FL": ref.fL, "FD": ref.fD, "FT": ref.fT, "FC": ref.fC, "FTH": ref.fth,
        "FB": ref.fb, "FZ": ref.fz, "FYD": ref.fyd}
    sizes = {"STATE0": 0, "ZY": nf + 2, "ZU": nf + 1, "ZQY": n + 2, "ZQU": n + 1, "ZM": nm + 1, "PHI": npar, "XR": 1,
             "GPHI": npar, "GX": 1, "TMAT": npar * npar, "CVEC": npar, "TC_AUG": npar * (npar + 1), "ZC": npar,
             "THETA": npar, "THETA_PREV": npar, "UR": 1, "YMR": 1, "YPREV": 1, "VPREV": 1, "MI": npar * npar,
             "EI": npar * npar, "LI": npar * npar, "DI": npar, "XI": npar, "STATE1": 0}
    n_acc = max(nf, npar * npar, nm, n, 1)      # accumulator scratch of the widest kernel, at B[0]
    kdata = [_kernel_data(k) for k in (ref.mv_y, ref.mv_u, ref.mv_qy, ref.mv_qu, ref.mv_m, ref.mv_x, ref.mv_ctl,
                                       ref.k_gphi, ref.k_gx, ref.k_T, ref.k_C, ref.k_pv, ref.k_ym)]
    flat = {k: np.ravel(np.asarray(v, np.int64)) for k, v in blocks.items()}
    for k, v in flat.items():
        if v.size and (v.min() < -(1 << 31) or v.max() >= (1 << 31)):
            raise ValueError(f"c-fx32 stores 32-bit words: the image's {k} does not fit int32")
    words = np.zeros(sum(a.size for a in flat.values()) + sum(sizes.values()), np.int32)
    off = 0
    views = {}
    for i, name in enumerate(FX_OFF):
        cnt = flat[name].size if name in flat else sizes[name]
        st.off[i] = off
        views[name] = words[off:off + cnt]
        if name in flat:
            views[name][...] = flat[name]
        off += cnt
    assert off == words.size
    buf = np.zeros(n_acc, np.int64)             # the scratch: written every step (RAM)
    plans = np.zeros(sum(d.size for d, _ in kdata), np.int64)     # constants (K: flash in the firmware image)
    off = 0
    for i, (d, any_l) in enumerate(kdata):
        st.koff[i] = off
        st.kanyl[i] = int(any_l)
        plans[off:off + d.size] = d
        off += d.size
    assert off == plans.size
    overflow = OverflowCounters(SIGNALS)
    st.p_W, st.p_B, st.p_K = words.ctypes.data, buf.ctypes.data, plans.ctypes.data
    st.p_ovf = overflow.counts.ctypes.data
    st.words, st.buf, st.plans = words, buf, plans
    st.overflow = overflow
    # host-side float views (computed here from the words: the C has no float) and the word views
    st.theta = np.zeros(npar)
    st.theta_scale = np.array(ref.theta_scale, np.float64)
    st.theta_q = views["THETA"]
    st.theta_frac = tuple(int(v) for v in ref.theta_frac)
    st.u_min, st.u_max = ref.u_min, ref.u_max
    st.u_scale, st.x_scale, st.ym_scale = ref.u_scale, ref.x_scale, ref.ym_scale
    st.q_lo, st.q_hi = ref.q_lo, ref.q_hi
    st._c_u = SIGNALS.index("u")
    st.raw = {"zy": views["ZY"], "zu": views["ZU"], "zqy": views["ZQY"], "zqu": views["ZQU"], "zm": views["ZM"],
              "phi": views["PHI"], "t_mat": views["TMAT"].reshape(npar, npar), "c_vec": views["CVEC"],
              "tc_aug": views["TC_AUG"].reshape(npar, npar + 1), "theta_raw": views["THETA"], "xr": views["XR"],
              "y_prev": views["YPREV"], "v_prev": views["VPREV"], "ur": views["UR"], "ymr": views["YMR"],
              "Mi": views["MI"].reshape(npar, npar), "Ei": views["EI"].reshape(npar, npar),
              "Li": views["LI"].reshape(npar, npar), "Di": views["DI"]}
    st.image = image
    st.target = "c-fx32"
    # design-time bound of the implicit solve's int64 intermediates (fixed.implicit_int64_worst): proved safe
    # when below 2**63; otherwise the C clamps (ovf64) may act, counted
    st.int64_worst, st.int64_worst_at, st.int64_proved = ref.int64_worst, ref.int64_worst_at, ref.int64_proved
    reset_fx32(st)
    return st


def reset_fx32(state: FxChannelState) -> None:
    """Filters, T and C to zero; theta to theta0 (raw); outputs and overflow counters cleared."""
    _RESET_FX(state)
    state.overflow.reset()
    state.ovf_total = 0
    float_views_fx32(state)


def step_q_fx32(state: FxChannelState, y: int, f_y: int, v: int, f_v: int, adapt: bool, f_u: int) -> int:
    """One c-fx32 step on words (``cfx_step_q``; :func:`firmware_py.targets.fixed.step_q`)."""
    return _STEP_FX(state, y, f_y, v, f_v, adapt, f_u)


def set_u_q_fx32(state: FxChannelState, u: int, f_u: int) -> None:
    """The applied actuator value as a word (``cfx_set_u_q``; :func:`firmware_py.targets.fixed.set_u_q`)."""
    _SET_U_FX(state, u, f_u)


def float_views_fx32(state: FxChannelState) -> None:
    """The float views (u, u_raw, x, y_model, track_err, theta) from the C state's words (host side)."""
    st = state
    u = st.u_q * st.u_scale
    st.u = st.u_max if u > st.u_max else (st.u_min if u < st.u_min else u)
    st.u_raw = st.u_raw_q * st.u_scale
    st.x = float(st.raw["xr"][0]) * st.x_scale
    st.y_model = st.y_model_q * st.ym_scale
    st.track_err = st.track_err_q * st.ym_scale
    np.multiply(st.theta_q, st.theta_scale, out=st.theta)


def _quantize(st, x: float, f: int) -> int:
    """fixedpoint.Quantizer (nearest, ties toward +inf; saturate at the channel's word, counted as 'u' by the
    caller) of a finite double, exactly: the host side of the float entry."""
    if x - x != 0.0 or abs(x) >= 2.0 ** (64 - f):     # +-inf (a caller-written u) or beyond every word
        return st.q_hi + 1 if x > 0 else st.q_lo - 1
    v = math.ldexp(x, f)                  # exact (below 2^64)
    r = math.floor(v)
    return r + 1 if v - r >= 0.5 else r


def _in_word(st, x: float, f: int, sig: int) -> tuple:
    """(word, fraction) that cfx_step_q rescales exactly into the channel's format f: the Quantizer's value (a
    NaN, only a caller-written u, is 0, counted; out of the word: saturated, counted); the rail -2^31, the
    interface's non-finite marker, goes in as -2^30 of fraction f - 1 (the same value, rescaled exactly)."""
    if x != x:
        st.overflow.counts[sig] += 1
        return 0, f
    q = _quantize(st, x, f)
    if q > st.q_hi or q < st.q_lo:
        st.overflow.counts[sig] += 1
        q = st.q_hi if q > st.q_hi else st.q_lo
    return (q >> 1, f - 1) if q == FX_NAN else (q, f)


def step_fx32(state: FxChannelState, y: float, v: float, adapt: bool = True) -> float:
    """One fixed-point channel step in C with float y, v (see :func:`firmware_py.targets.fixed.step`): y, v and
    the applied u (``state.u``, may be set by the caller) quantized here as fixed.py's Quantizers do (host side),
    then ``cfx_step_q`` on the channel's own formats; returns u (float) and refreshes the float views."""
    st = state
    if not (math.isfinite(y) and math.isfinite(v)):
        st.faults |= FAULT_INPUT
        st.input_rejects += 1
        return st.u
    yq, fy = _in_word(st, y, st.f_y, _SIG_Y)
    vq, fv = _in_word(st, v, st.f_v, _SIG_V)
    uq, fu = _in_word(st, st.u, st.f_u, _SIG_U)
    st.u_q = uq << (st.f_u - fu)                      # (the rail -2^31 as the int32 field holds it)
    _STEP_FX(st, yq, fy, vq, fv, adapt, st.f_u)
    float_views_fx32(st)
    st.track_err = y - st.y_model
    return st.u


_SIG_Y, _SIG_V, _SIG_U = SIGNALS.index("y"), SIGNALS.index("v"), SIGNALS.index("u")


#: the two targets' channel modules (``init``, ``reset``, ``step``, ``FAULT_INPUT``, ``FAULT_OUTPUT``, ``TARGET``)
_MODULES = {t: SimpleNamespace(TARGET=t, init=i, reset=r, step=f, FAULT_INPUT=FAULT_INPUT, FAULT_OUTPUT=FAULT_OUTPUT)
            for t, i, r, f in (("c-f32", init_f32, reset_f32, step_f32), ("c-fx32", init_fx32, reset_fx32, step_fx32))}
_MODULES["c-fx32"].step_q = step_q_fx32          # the word interface of the integer shell
_MODULES["c-fx32"].set_u_q = set_u_q_fx32
_MODULES["c-fx32"].float_views = float_views_fx32
#: the overflow total the integer shell's telemetry reads (the C state's ovf_total)
FxChannelState.ovf_total_q = property(lambda self: self.ovf_total)


def channel_module(target):
    """The channel module of a native target ('c-f32', 'c-fx32': a name or a registry Target)."""
    try:
        return _MODULES[str(target)]
    except KeyError:
        raise ValueError(f"native targets are {', '.join(NATIVE_TARGETS)}, not {target!r}") from None
