"""Investigation (issue 14): why the f32 target is 0.16 ft from f64 over the DBC wire quantisation, 0.021 ft without.

Flies the 300 s waypoint mission in-process through :class:`~hil_bridge.links.quantized.QuantizedInprocLink`
(what a CAN or PIL run does) with pieces of the f32 firmware swapped one at a time, and reports the largest 3-D
position distance from the f64 reference flown through the same wire (the accuracy test of
tests/test_pil_acceptance.py). Because that figure is one draw of a sensitive map (a single one-LSB change of one
sensor at one tick moves f64 itself by up to 0.12 ft over this trajectory), every variant is also flown on an
ensemble: relative noise of +-2**-24 (half a float32 ulp) on the plant's sensor values before the wire, seed s,
compared with f64 flown with the same seed s.

Run: ``python benchmarks/bench_f32_wire.py [--seeds N] [--no-wire] [variant ...]`` (about 2 s per flight).

Measured (2026-12-18, over the wire; single draw | median, max over 12 seeds unless "6"):

- f64 with the noise vs f64 without: 0.080, 0.442 (7 of 12 seeds above 0.05 ft); in-process 0.001, 0.001
- f32: 0.160 | 0.174, 0.610; in-process 0.021 | 0.007, 0.012 (6)
- f32 local-origin posture (the prototype below): 0.051 | 0.102, 0.494 (lower than f32 in 9 of 12 paired seeds,
  sign test p 0.15); in-process 0.024 | 0.007, 0.016 (6); its posture error alone 13x smaller (3.7e-7 vs 4.8e-6 ft)
- f64 shell, f32 channels, double decode: 0.053 | 0.091, 0.486; f32 shell, f64 channels: 0.198 | 0.169, 0.472 (6)
- oracles, f64 firmware: float32 decode 0.077 | 0.310, 0.473 (6); all sensors correctly rounded to float32 0.241
  | 0.248, 0.410 (6); the same but x, y exact (an ideal local origin) 0.300 | 0.240, 0.351 (6)

No float32 firmware (it must hold its sensors in float32 at least) gets under 0.05 ft over the wire other than by
the draw: the criterion is below the f64 reference's own sensitivity on this trajectory.
"""
from __future__ import annotations

import argparse
import functools
import types

import numpy as np

from firmware_py.targets import channel_module as _orig_channel_module
from firmware_py.targets import f32 as _m32
from firmware_py.targets import f64 as _m64
from firmware_py.fw_math import f32, sincos_f32
from firmware_py.guidance import path_follower as _pf
from firmware_py.guidance import reference as _ref
from firmware_py.vehicle import control as _control
from hil_bridge.links.quantized import QuantizedInprocLink
from hil_bridge.runner import InProcessLink
from hil_bridge.scenarios.missions import run_mission

DURATION_S = 300.0
POS = [6, 7, 8]
CHANNELS = ("course", "depth", "surge")
XY = (6, 7)


def _mixed_channels(f32_channels):
    """A channel module whose init gives float32 channels for the names in ``f32_channels`` (init order is the
    image's: course, depth, surge), float64 for the others; step/reset dispatch on the state's class."""
    calls = [0]

    def init(img):
        name = CHANNELS[calls[0] % 3]
        calls[0] += 1
        return (_m32 if name in f32_channels else _m64).init(img)
    return types.SimpleNamespace(init=init, step=_m64.step, reset=_m64.reset, FAULT_INPUT=_m64.FAULT_INPUT,
                                 FAULT_OUTPUT=_m64.FAULT_OUTPUT)


class _Link(QuantizedInprocLink):
    """The wire (decode ``real``), optional float32 rounding of some decoded sensors (an oracle of a float32
    decode), optional relative noise on the plant's sensors before the wire (the ensemble)."""

    def __init__(self, real, seed=None, round32=(), wire=True):
        super().__init__(target={"single": "f32", "double": "f64"}[real])
        self.rng = None if seed is None else np.random.default_rng(seed)
        self.round32 = list(round32)
        self.wire = wire
        self._n = np.zeros(14)

    def send_sensors(self, tick, sensors):
        if self.rng is not None:
            np.multiply(sensors, 1.0 + self.rng.uniform(-2.0 ** -24, 2.0 ** -24, 14), out=self._n)
            sensors = self._n
        if self.wire:
            super().send_sensors(tick, sensors)
        else:
            InProcessLink.send_sensors(self, tick, sensors)
            self._s_ok = True
        for i in self.round32:
            self._s[i] = float(np.float32(self._s[i]))

    def send_actuators(self, tick, act):
        if self.wire:
            super().send_actuators(tick, act)
        else:
            InProcessLink.send_actuators(self, tick, act)


#: name -> (vehicle target (its shell), f32 channels or None for the target's own, decode, sensors rounded to float32)
VARIANTS = {
    "f64 reference": ("f64", None, "double", ()),
    "f32 firmware": ("f32", None, "single", ()),
    "f32 double-decode": ("f32", None, "double", ()),
    "f64 single-decode": ("f64", None, "single", ()),
    "f64 sensors->float32": ("f64", None, "double", tuple(range(14))),
    "f64 sensors->float32 but x,y": ("f64", None, "double", tuple(i for i in range(14) if i not in XY)),
    "f64 x,y->float32": ("f64", None, "double", XY),
    "f32 shell, f64 channels": ("f32", (), "single", ()),
    "f32 shell, f64 channels, double-decode": ("f32", (), "double", ()),
    "f64 shell, f32 channels": ("f64", CHANNELS, "double", ()),
    "f64 shell, f32 course": ("f64", ("course",), "double", ()),
    "f64 shell, f32 depth": ("f64", ("depth",), "double", ()),
    "f64 shell, f32 surge": ("f64", ("surge",), "double", ()),
}


# --- prototype: the f32 shell's reference point and error posture about the segment start (a local origin) ---

def reference_at_f32_local(seg, n_seg, t_s, out, cache):
    """:func:`~firmware_py.guidance.reference.reference_at_f32` that also leaves, in ``cache[5:9]``, the float32
    displacement of the reference point from its segment's start and that start (x_i, y_i): the posture then
    subtracts two small numbers instead of two positions of up to 230 ft (float32 ulp 1.5e-5 ft there)."""
    i = _ref.reference_at_f32(seg, n_seg, t_s, out, cache)
    x, y = float(seg[i, 1]), float(seg[i, 2])
    u, r = float(seg[i, 5]), float(seg[i, 6])
    dt = f32(t_s - float(seg[i, 0]))
    if dt < 0.0:
        dt, u, r = 0.0, 0.0, 0.0
    s0, c0 = cache[1], cache[2]
    if f32(abs(r) * dt) > _ref._F_1E9:
        s1, c1 = cache[3], cache[4]
        q = f32(u / r)
        ddx, ddy = f32(q * f32(s1 - s0)), -f32(q * f32(c1 - c0))
    else:
        ud = f32(u * dt)
        ddx, ddy = f32(ud * c0), f32(ud * s0)
    cache[5:9] = [ddx, ddy, x, y]
    return i


def error_posture_f32_local(x, y, z, psi, ref_x, ref_y, ref_z, ref_psi, r0_ft, out, ref_sc=None):
    """:func:`~firmware_py.guidance.path_follower.error_posture_f32` about the segment start (``_LOCAL`` holds the
    cache of :func:`reference_at_f32_local`)."""
    c = _LOCAL[0]
    if ref_sc is None or len(c) < 9:
        return _pf.error_posture_f32(x, y, z, psi, ref_x, ref_y, ref_z, ref_psi, r0_ft, out, ref_sc)
    sr, cr = ref_sc
    ddx, ddy, xi, yi = c[5], c[6], c[7], c[8]
    dx = f32(f32(ddx - f32(r0_ft * cr)) - f32(x - xi))
    dy = f32(f32(ddy - f32(r0_ft * sr)) - f32(y - yi))
    s, co = sincos_f32(psi)
    out[0] = f32(co * dx) + f32(s * dy)
    out[1] = f32(-s * dx) + f32(co * dy)
    out[2] = _pf.wrap_pi_f32(f32(ref_psi - psi))
    out[3] = ref_z - z


_LOCAL = [[]]


def _local_setup(self):
    _orig_setup(self)
    if self.shell_math == "f32":
        self._sc.extend([0.0] * 4)
        _LOCAL[0] = self._sc
        self._ref_at = functools.partial(reference_at_f32_local, cache=self._sc)


_orig_setup = _control.VehicleState._setup_math
PROTOTYPES = {"f32 local-origin posture": ("f32", None, "single", ())}


def fly(variant, seed=None, wire=True):
    """Plant state (n, 12) of one flight of ``variant`` (a VARIANTS or PROTOTYPES key, or its tuple)."""
    proto = variant in PROTOTYPES
    target, f32ch, real, round32 = (PROTOTYPES[variant] if proto else VARIANTS[variant]) \
        if isinstance(variant, str) else variant
    if f32ch is not None:
        _control.channel_module = lambda _t: _mixed_channels(f32ch)
    if proto:
        _control.VehicleState._setup_math = _local_setup
        _control.error_posture_f32 = error_posture_f32_local
    try:
        _, res = run_mission("waypoints", duration=DURATION_S, ts=0.1, target=target,
                             link_obj=_Link(real, seed, round32, wire))
    finally:
        _control.channel_module = _orig_channel_module
        _control.VehicleState._setup_math = _orig_setup
        _control.error_posture_f32 = _pf.error_posture_f32
    return res.state


def divergence(a, b):
    """(largest 3-D position distance in ft, its tick)."""
    d = np.sqrt(np.sum((a[:, POS] - b[:, POS]) ** 2, axis=1))
    return float(d.max()), int(d.argmax())


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=6)
    ap.add_argument("--no-wire", action="store_true", help="in-process, no wire quantisation (decode ignored)")
    ap.add_argument("variants", nargs="*", default=[v for v in VARIANTS if v != "f64 reference"])
    a = ap.parse_args(argv)
    wire = not a.no_wire
    ref = {s: fly("f64 reference", s, wire) for s in [None] + list(range(a.seeds))}
    floor = [divergence(ref[s], ref[None])[0] for s in range(a.seeds)]
    print(f"{'variant':42s} {'single':>14s} | ensemble vs f64 same seed: median  max   (seeds {a.seeds})")
    print(f"{'f64 with the noise vs f64 without':42s} {'':>14s} | {np.median(floor):.3f} {max(floor):.3f}  "
          + " ".join(f"{v:.3f}" for v in floor), flush=True)
    for v in a.variants:
        d0, k0 = divergence(fly(v, None, wire), ref[None])
        ens = [divergence(fly(v, s, wire), ref[s])[0] for s in range(a.seeds)]
        print(f"{v:42s} {d0:.4f} @{k0:5d} | {np.median(ens):.3f} {max(ens):.3f}  "
              + " ".join(f"{x:.3f}" for x in ens), flush=True)


if __name__ == "__main__":
    main()
