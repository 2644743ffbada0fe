"""Step time per target: one DAC channel (course) and the whole vehicle (3 channels + path follower), against
the f64 target with exact integration (``f64-exact``, ADP_INTEGRATOR = 0), measured in the same run; ``f64`` is
the default implicit network every other target shares; ``c-f32``/``c-fx32`` are the f32/fx32 step code
compiled from C (:mod:`firmware_py.targets.c_channel`, ctypes call included). Prints one JSON object.

For the native targets ``vehicle_us`` is the C vehicle shell (:file:`firmware_py/c/vehicle.c`, the whole vehicle
step in one ctypes call, what ``vehicle.init`` gives for them) and ``vehicle_python_shell_us`` the Python vehicle
step around the same C channels (``vehicle.init(image, shell="python")``), for comparison.
``vehicle_minus_channels_us`` can be negative for the C shell: ``channel_us`` includes one ctypes call per
channel step, which the C shell does not pay.

Ranges for the fixed-point targets come from a 300-tick f64 reference flight of the waypoint mission.
"""
import dataclasses
import json
import time

import numpy as np

from firmware_py import vehicle
from firmware_py.design.target_image import build_target_image
from firmware_py.design.vehicle_image import build_vehicle_image
from firmware_py.targets import TARGETS as REGISTRY, channel_module, record, target_names
from hil_bridge.scenarios import accuracy
from hil_bridge.scenarios.missions import build_mission, mission_params

#: the float and fixed-point targets of the registry (analog is a study, not a step-time figure), after the baseline
TARGETS = ("f64-exact",) + tuple(n for n in target_names() if REGISTRY[n].kind in ("float", "fixed"))
#: the fast targets: more repetitions
_FAST = target_names(kind="float", native=False) + ("f64-exact",)
_NATIVE = target_names(native=True)


def _time(fn, n):
    t0 = time.perf_counter()
    for _ in range(n):
        fn()
    return (time.perf_counter() - t0) / n * 1e6


def main():
    p = mission_params()
    ticks = 301
    ref = build_vehicle_image(p, build_mission("waypoints"), 0.1, target="f64", models=accuracy._models("thesis"))
    rec = dataclasses.replace(ref, target="record", channels={
        c: build_target_image(i, "record", capacity=ticks + 10) for c, i in ref.channels.items()})
    fw0, res = accuracy.fly(rec, ticks)
    logs = {c: record.signals(fw0.ch[c]) for c in fw0.ch}
    sens = res.sensors
    out = {"channel_us": {}, "vehicle_us": {}, "substeps": {}}
    # the float64 reference with the matrix-exponential network (ADP_INTEGRATOR = 0), the baseline
    exact = build_vehicle_image(mission_params(ADP_INTEGRATOR=0), build_mission("waypoints"), 0.1, target="f64",
                                models=accuracy._models("thesis"))
    for tg in TARGETS:
        if tg == "f64-exact":
            img = exact
        else:
            img = accuracy._target_vehicle_image(ref, tg, logs) if tg != "f64" else ref
        out["substeps"][tg] = {c: ([i.integrator, i.substeps] if hasattr(i, "kind") else [i.spec.integrator, i.spec.substeps])
                               for c, i in img.channels.items()}
        mod = channel_module("f64" if tg == "f64-exact" else tg)
        for ch in ("course", "depth", "surge"):
            st = mod.init(img.channels[ch])
            lg = logs[ch]
            ys, vs = [float(v) for v in lg["y"][:200]], [float(v) for v in lg["v"][:200]]
            k = [0]

            def one():
                i = k[0] % 200
                mod.step(st, ys[i], vs[i])
                k[0] += 1
            n = 50_000 if tg in _NATIVE else 2000 if tg in _FAST else (300 if ch == "course" else 30)
            out["channel_us"].setdefault(tg, {})[ch] = _time(one, n)
        for shell, key in (("auto", "vehicle_us"), ("python", "vehicle_python_shell_us")):
            if shell == "python" and tg not in _NATIVE:
                continue
            fw = vehicle.init(img, shell=shell)
            act = np.zeros(5)
            vehicle.command(fw, "arm")
            vehicle.step(fw, sens[0], True, act)
            vehicle.command(fw, "arm")
            vehicle.command(fw, "mode", "MISSION")
            j = [1]

            def vstep():
                vehicle.step(fw, sens[1 + j[0] % 299], True, act)
                j[0] += 1
            n = (100_000 if shell == "auto" else 20_000) if tg in _NATIVE else 1000 if tg in _FAST else 20
            out.setdefault(key, {})[tg] = _time(vstep, n)
    base = out["vehicle_us"]["f64-exact"]
    out["vehicle_speedup_vs_f64_exact"] = {t: base / v for t, v in out["vehicle_us"].items()}
    out["goal"] = "vehicle step f32/fx32 >= 20x faster than f64-exact and f32 < 30 us"
    out["vehicle_python_shell_speedup_vs_f64_exact"] = {t: base / v for t, v in out["vehicle_python_shell_us"].items()}
    # the vehicle step without the three channel steps (path follower, checks, telemetry): the shell's cost
    for tg in _NATIVE:
        ch = sum(out["channel_us"][tg].values())
        out.setdefault("vehicle_minus_channels_us", {})[tg] = out["vehicle_us"][tg] - ch
        out.setdefault("vehicle_python_shell_minus_channels_us", {})[tg] = out["vehicle_python_shell_us"][tg] - ch
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
