"""Accuracy of the hardware targets against the float64 reference, on the same scenario.

Missions (:func:`mission_accuracy`): the thesis mission is flown once with the ``record`` target (the f64
reference step code that logs every channel signal); that run is the reference and its logs are the ranges
from which :func:`firmware_py.design.target_image.build_target_image` sizes each fixed-point target. Then
each target flies the same mission (same plant, same commands, same initial models). Per target:

- ``actuator_err``: max and RMS |a_target - a_f64| per actuator (rad or RPM) and in LSB of a 12-bit command
  over the actuator's range (surfaces +-ACT_SURF_MAX, shaft ACT_RPM_MIN..ACT_RPM_MAX);
- ``position_div_ft``: max over ticks of the 3-D distance between the two vehicles;
- ``theta_rel_err_final``: per channel ||theta - theta_f64|| / ||theta_f64|| at the end;
- ``metrics``: the mission metrics (range, cross-track, depth error) beside f64's;
- ``overflow``: saturations per signal (summed over the three channels) and ``wraps`` (always 0: every
  fixed-point operation saturates); ``gp_bound_hits``, ``sat_freezes``;
- with ``word_lengths``: the sweep and ``min_word_bits_within_tol`` (position within ``tol_ft``).

The analog target (every channel on the circuit of :mod:`firmware_py.targets.analog`) is flown scaled by
range analysis of the same reference (the report) and, under ``unscaled``, at 1 V per unit; ``rail_hits``
counts railed node evaluations (sub-steps x elements), ``circuit`` gives the sub-steps, the network bandwidth
lambda max tr(-T) and the largest lambda a 1 MHz op-amp realizes.

Studies (:func:`study_accuracy`): ``linear``/``pendulum`` channel studies on f32/fxW/analog (same plant, same
reference); ``network`` (two neurons, fixed T and C) on f32 and the analog circuit; ``first-order``
(:func:`first_order_study`): the Appendix C circuit of Figure 5-1 (lambda 1, alpha 10, q0 2, period 8 s)
with a 10 V square-wave reference, rails-free (the f64 reference of the continuous equations), unscaled
(1 V per unit, +-10 V rails) and scaled by the loop scale from the rails-free run's node ranges.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from firmware_py import vehicle
from firmware_py.dac import first_order as fo
from firmware_py.design import ChannelSpec, analog_design, build_image, find_hk
from firmware_py.design.target_image import build_target_image
from firmware_py.design.vehicle_image import build_vehicle_image
from firmware_py.estimators import hopfield
from firmware_py.targets import analog, channel_module, get_target, record, target_names
from firmware_py.targets.registry import REFERENCE
from hil_bridge.runner import make_plant, run_lockstep
from hil_bridge.scenarios import studies
from hil_bridge.scenarios.missions import build_mission, mission_metrics, mission_params

__all__ = ["mission_accuracy", "study_accuracy", "fly", "ACT_NAMES", "TOL_FT", "analog_network", "analog_first_order"]

ACT_NAMES = ("stern_rudder", "bow_rudder", "stern_planes", "bow_planes", "shaft")
TOL_FT = 2.0
#: targets compared with f64 by default: the Python targets (the C builds are bit-identical to f32 and fx32)
STUDY_TARGETS = tuple(n for n in target_names(native=False) if n != REFERENCE)
#: a mission compares the digital ones (the analog circuit is a study of its own)
MISSION_TARGETS = tuple(n for n in STUDY_TARGETS if get_target(n).kind != "analog")
_SIGNAL_SUM = ("overflow",)


def _models(which):
    from hil_bridge.scenarios.missions import _models as m
    return m(which)


def fly(image, ticks: int, progress: bool = False):
    """Fly a vehicle image on the standard plant (arm + MISSION at tick 1); returns (fw_state, RunResult)."""
    fw = vehicle.init(image)
    plant, sensors = make_plant(2.0)
    res = run_lockstep(plant, sensors, fw, ticks=ticks, commands=[(1, "arm", None), (1, "mode", "MISSION")],
                       progress=progress)
    return fw, res


def _target_vehicle_image(ref_image, target, logs, **kw):
    if get_target(target).kind == "analog":
        kw.pop("integrator", None)
    chans = {ch: build_target_image(img, target, ranges=logs.get(ch), **kw) for ch, img in ref_image.channels.items()}
    name = next(iter(chans.values())).target
    # a float target flies its own precision end to end (f32, c-f32: the float32 vehicle image, the single-
    # precision shell of the MCU build); fixed point and analog: a float64 image around the channels
    t = get_target(name)
    dtype = t.dtype if t.is_float and t.dtype is not None else np.float64
    return dataclasses.replace(ref_image, target=name, channels=chans, dtype=dtype)


def _compare(ref_res, ref_fw, res, fw, params, r0):
    p = params
    rng = np.array([2 * p.get("ACT_SURF_MAX")] * 4 + [p.get("ACT_RPM_MAX") - p.get("ACT_RPM_MIN")])
    lsb = rng / 4096.0
    d = np.abs(res.actuators - ref_res.actuators)
    act = {}
    for i, name in enumerate(ACT_NAMES):
        mx, rms = float(d[:, i].max()), float(np.sqrt(np.mean(d[:, i] ** 2)))
        act[name] = {"max": mx, "rms": rms, "max_lsb12": mx / lsb[i], "rms_lsb12": rms / lsb[i]}
    pos = np.column_stack([res.telem("x_ft"), res.telem("y_ft"), res.telem("z_ft")])
    pos0 = np.column_stack([ref_res.telem("x_ft"), ref_res.telem("y_ft"), ref_res.telem("z_ft")])
    div = float(np.max(np.linalg.norm(pos - pos0, axis=1)))
    th_err = {}
    for ch in ("course", "depth", "surge"):
        a, b = np.asarray(fw.ch[ch].theta, float), np.asarray(ref_fw.ch[ch].theta, float)
        th_err[ch] = float(np.linalg.norm(a - b) / np.linalg.norm(b))
    ovf = {}
    for ch in ("course", "depth", "surge"):
        for k, v in fw.ch[ch].overflow.as_dict().items():
            ovf[k] = ovf.get(k, 0) + v
    m = mission_metrics(res, r0)
    return {
        "actuator_err": act, "position_div_ft": div, "theta_rel_err_final": th_err,
        "theta_rel_err_max": max(th_err.values()),
        "metrics": {"range_mean_ft": m["range_ft"]["mean"], "range_max_ft": m["range_ft"]["max"],
                    "cross_track_mean_ft": m["cross_track_ft"]["mean"], "depth_err_mean_ft": m["depth_err_ft"]["mean"],
                    "resolve_time_s": m["resolve_time_s"]},
        "theta_final": {ch: [float(v) for v in fw.ch[ch].theta] for ch in ("course", "depth", "surge")},
        "overflow": ovf, "overflow_total": int(sum(ovf.values())), "wraps": 0,
        # fx targets: clamps of the implicit solve's int64 intermediates (also inside "overflow")
        "int64_clamps": int(sum(getattr(fw.ch[ch], "ovf64", 0) for ch in fw.ch)),
        "gp_bound_hits": int(sum(fw.ch[ch].gp_bound_hits for ch in fw.ch)),
        "sat_freezes": int(sum(fw.ch[ch].sat_freezes for ch in fw.ch)),
        "substeps": {ch: int(getattr(fw.ch[ch].image, "substeps", 0) or 0) for ch in fw.ch},
        "wall_time_s": res.wall_s,
    }


def _track_series(res):
    """t, x, y, z (ft) of a run, for the plots."""
    return {"t": np.asarray(res.t_s, float), "x": np.asarray(res.telem("x_ft"), float), "y": np.asarray(res.telem("y_ft"), float),
            "z": np.asarray(res.telem("z_ft"), float)}


def _analog_mission(ref_img, logs, ticks, ref_res, ref_fw, p, r0, margin, analog_options, series, progress):
    """The vehicle with every channel on the analog circuit: scaled by range analysis (the report) and, beside
    it, unscaled (1 V per unit) with the same parts."""
    opts = dict(analog_options or {})
    img = _target_vehicle_image(ref_img, "analog", logs, margin=margin, analog_options=opts)
    fw, res = fly(img, ticks)
    rep = _compare(ref_res, ref_fw, res, fw, p, r0)
    rep["rail_hits"] = rep["overflow_total"]
    a = {ch: fw.ch[ch].image.analog for ch in fw.ch}
    rep["circuit"] = {"substeps": {ch: int(fw.ch[ch].image.substeps) for ch in fw.ch},
                      "network_bw_rad_s": {ch: a[ch]["network_bw_rad_s"] for ch in a},
                      "lam": {ch: float(fw.ch[ch].image.channel.spec.lam) for ch in fw.ch},
                      "lam_max_realizable": {ch: a[ch]["lam_max_realizable"] for ch in a},
                      "lam_realizable": {ch: a[ch]["lam_realizable"] for ch in a},
                      "options": {k: a["course"][k] for k in ("v_rail", "mult_gain_err", "mult_offset_v", "leak_per_s")}}
    if series is not None:
        series["analog"] = _track_series(res)
    if progress:
        progress("analog (unscaled)")
    img_u = _target_vehicle_image(ref_img, "analog", {ch: None for ch in logs}, margin=margin,
                                  analog_options=dict(opts, scaled=False))
    fw_u, res_u = fly(img_u, ticks)
    ru = _compare(ref_res, ref_fw, res_u, fw_u, p, r0)
    rep["unscaled"] = {k: ru[k] for k in ("position_div_ft", "theta_rel_err_final", "theta_rel_err_max", "overflow",
                                           "overflow_total", "actuator_err", "metrics")}
    rep["unscaled"]["rail_hits"] = ru["overflow_total"]
    return rep


def mission_accuracy(kind="waypoints", targets=MISSION_TARGETS, word_lengths=None, duration=300.0,
                     ts=0.1, models="identified", margin=2.0, integrator=None, tol_ft=TOL_FT, progress=None,
                     analog_options=None, series=None):
    """Fly the reference and every target on one mission; returns {target: report, 'f64': reference metrics}.

    ``analog_options``: circuit settings of the analog target
    (:func:`firmware_py.design.analog_design.design_channel`);
    ``series``: a dict filled with {target: {'x', 'y', 'z'} ft arrays} (f64 included) for the plots.
    """
    p = mission_params()
    ticks = int(round(duration / ts)) + 1
    ref_img = build_vehicle_image(p, build_mission(kind), ts, target="f64", models=_models(models))
    rec_img = dataclasses.replace(ref_img, target="record", channels={
        ch: build_target_image(img, "record", capacity=ticks + 10) for ch, img in ref_img.channels.items()})
    ref_fw, ref_res = fly(rec_img, ticks)
    logs = {ch: record.signals(ref_fw.ch[ch]) for ch in ref_fw.ch}
    if series is not None:
        series["f64"] = _track_series(ref_res)
    r0 = p.get("PF_R0")
    m = mission_metrics(ref_res, r0)
    out = {"f64": {"metrics": {"range_mean_ft": m["range_ft"]["mean"], "range_max_ft": m["range_ft"]["max"],
                               "cross_track_mean_ft": m["cross_track_ft"]["mean"],
                               "depth_err_mean_ft": m["depth_err_ft"]["mean"], "resolve_time_s": m["resolve_time_s"]},
                   "theta_final": {ch: [float(v) for v in ref_fw.ch[ch].theta] for ch in ref_fw.ch},
                   "wall_time_s": ref_res.wall_s}}
    for tg in targets:
        kind_t = get_target(tg).kind
        if progress:
            progress(tg)
        if kind_t == "analog":
            out[tg] = _analog_mission(ref_img, logs, ticks, ref_res, ref_fw, p, r0, margin, analog_options, series, progress)
            continue
        img = _target_vehicle_image(ref_img, tg, logs, margin=margin, integrator=integrator)
        fw, res = fly(img, ticks)
        out[tg] = _compare(ref_res, ref_fw, res, fw, p, r0)
        if series is not None:
            series[tg] = _track_series(res)
    if word_lengths:
        sweep = []
        best = None
        for w in word_lengths:
            if progress:
                progress(f"fx{w}")
            try:
                img = _target_vehicle_image(ref_img, f"fx{w}", logs, margin=margin, integrator=integrator)
                fw, res = fly(img, ticks)
                r = _compare(ref_res, ref_fw, res, fw, p, r0)
                row = {"word_bits": w, "position_div_ft": r["position_div_ft"], "theta_rel_err_max": r["theta_rel_err_max"],
                       "overflow_total": r["overflow_total"], "shaft_max_lsb12": r["actuator_err"]["shaft"]["max_lsb12"]}
            except ValueError as exc:
                row = {"word_bits": w, "error": str(exc), "position_div_ft": None}
            sweep.append(row)
            ok = row["position_div_ft"] is not None and math.isfinite(row["position_div_ft"]) and row["position_div_ft"] <= tol_ft
            if ok and best is None:
                best = w
            elif not ok:
                best = None       # smallest word from which all longer ones stay within tolerance
        out["word_length_sweep"] = {"tol_ft": tol_ft, "rows": sweep, "min_word_bits_within_tol": best}
    return out


# ------------------------------------------------------------------------------------------------- studies
def _study_setup(name, kw):
    p = dict(studies.DEFAULTS[name])
    p.update({k: v for k, v in kw.items() if v is not None})
    from sim_plant.linear_plants import InvertedPendulum, depth_model_tf, linear_depth_plant
    common = dict(lam=p["lam"], neuron=p["neuron"], integrator=p["integrator"], estimator="hopfield",
                  maxval=p["maxval"], substeps=p["substeps"], alpha_rad_s=p["alpha"], ts_s=p["ts"])
    if name == "linear":
        num, den = depth_model_tf(p["speed"])
        spec = ChannelSpec(n_order=3, m_zeros=0, ref_bw_rad_s=1.0, obs_bw_rad_s=2.0, theta0=(0.1,) * 7,
                           model_num=tuple(num), model_den=tuple(den), gp_beta=p["gp_beta"], **common)
        mk = lambda: linear_depth_plant(ts_s=p["ts"], depth0_ft=1.0, speed_fps=p["speed"], noise_std=0.0)  # noqa: E731
        vf = lambda t: studies._square(t, 0.2)  # noqa: E731
    else:
        pl = InvertedPendulum(ts_s=p["ts"], y0_rad=0.01, u_min=-30.0, u_max=30.0)
        num, den = pl.linearization()
        spec = ChannelSpec(n_order=2, m_zeros=0, ref_bw_rad_s=1.0, obs_bw_rad_s=4.0, theta0=(0.1,) * 5,
                           model_num=tuple(num), model_den=tuple(den), gp_beta=p["gp_beta"], u_min=-30.0, u_max=30.0,
                           **common)
        mk = lambda: InvertedPendulum(ts_s=p["ts"], y0_rad=0.01, u_min=-30.0, u_max=30.0)  # noqa: E731
        vf = lambda t: studies._square(t, 0.5, 0.1)  # noqa: E731
    image = build_image(spec)
    theta_true = find_hk(den, num, image.pstar, image.q).theta
    return image, mk, vf, int(round(p["duration"] / p["ts"])), theta_true, p["ts"]


def _run_channel(mod, timg, mk, vf, n, ts):
    plant = mk()
    st = mod.init(timg)
    u_s = np.zeros(n + 1)
    y_s = np.zeros(n + 1)
    ym = np.zeros(n + 1)
    th = np.zeros((n + 1, len(st.theta)))
    for k in range(n + 1):
        u = mod.step(st, plant.measure(), vf(k * ts))
        u_s[k], y_s[k], ym[k], th[k] = u, plant.output(), st.y_model, st.theta
        if not math.isfinite(y_s[k]) or abs(y_s[k]) > 1e12:
            u_s[k + 1:] = np.nan
            y_s[k + 1:] = np.nan
            break
        if k < n:
            plant.step(u)
    return st, u_s, y_s, ym, th


def _channel_study(name, targets, kw, word_lengths, margin, integrator, series=None):
    image, mk, vf, n, theta_true, ts = _study_setup(name, kw)
    rst, u0, y0, ym0, th0 = _run_channel(record, build_target_image(image, "record", capacity=n + 10), mk, vf, n, ts)
    logs = record.signals(rst)
    tail = slice(int(0.8 * (n + 1)), None)
    t_ax = np.arange(n + 1) * ts
    if series is not None:
        series["f64"] = (t_ax, th0)
    out = {"f64": {"theta_final": th0[-1].tolist(), "theta_rel_err_true": float(np.linalg.norm(th0[-1] - theta_true) / np.linalg.norm(theta_true)),
                   "tracking_err_max_last": float(np.max(np.abs(y0[tail] - ym0[tail]))), "max_abs_output": float(np.nanmax(np.abs(y0)))}}
    u_span = 60.0 if name == "pendulum" else float(np.nanmax(np.abs(u0))) * 2 or 1.0

    def one(tg):
        try:
            timg = build_target_image(image, tg, ranges=logs, margin=margin, integrator=integrator)
            st, u, y, ym, th = _run_channel(channel_module(tg), timg, mk, vf, n, ts)
        except ValueError as exc:
            return {"available": False, "reason": str(exc)}
        if series is not None and tg in targets:
            series[tg] = (t_ax, th)
        d = np.abs(u - u0)
        return {"u_err_max": float(np.nanmax(d)), "u_err_rms": float(np.sqrt(np.nanmean(d ** 2))),
                "u_err_max_lsb12": float(np.nanmax(d)) / (u_span / 4096),
                "y_err_max": float(np.nanmax(np.abs(y - y0))),
                "theta_final": th[-1].tolist(), "theta_rel_err_final": float(np.linalg.norm(th[-1] - th0[-1]) / np.linalg.norm(th0[-1])),
                "tracking_err_max_last": float(np.nanmax(np.abs(y[tail] - ym[tail]))),
                "overflow": st.overflow.as_dict(), "overflow_total": st.overflow.total(), "wraps": 0,
                "gp_bound_hits": st.gp_bound_hits, "substeps": int(getattr(timg, "substeps", 0) or 0)}
    for tg in targets:
        out[tg] = one(tg)
    if word_lengths:
        rows = [{"word_bits": w, **{k: v for k, v in one(f"fx{w}").items() if k in ("u_err_max", "theta_rel_err_final", "y_err_max", "overflow_total", "reason")}}
                for w in word_lengths]
        out["word_length_sweep"] = {"rows": rows}
    return out


def analog_network(options=None, scale=1.0, duration=20.0, h=1e-3, t_mat=((-1.0, 0.1), (0.1, -2.0)), c_vec=(1.0, 0.5),
                   theta0=(0.1, 0.1), lam=1.0):
    """Two-neuron network circuit (eq. 5-12): T, C as held voltages (x ``scale``), theta at 1 V/unit."""
    o = options or analog.AnalogOptions()
    t_v = np.array(t_mat, float) * scale
    c_v = np.array(c_vec, float) * scale
    v = np.array(theta0, float)
    k = np.zeros((4, 2))
    tmp = np.zeros(2)
    n = int(round(duration / h))
    th = np.zeros((n + 1, 2))
    th[0] = v
    for i in range(n):
        analog.network_derivatives(v, t_v, c_v, lam, o, k[0])
        np.multiply(k[0], 0.5 * h, out=tmp); tmp += v
        analog.network_derivatives(tmp, t_v, c_v, lam, o, k[1])
        np.multiply(k[1], 0.5 * h, out=tmp); tmp += v
        analog.network_derivatives(tmp, t_v, c_v, lam, o, k[2])
        np.multiply(k[2], h, out=tmp); tmp += v
        analog.network_derivatives(tmp, t_v, c_v, lam, o, k[3])
        v += h / 6 * (k[0] + 2 * k[1] + 2 * k[2] + k[3])
        np.clip(v, -o.v_rail, o.v_rail, out=v)
        th[i + 1] = v
    return np.arange(n + 1) * h, th


def analog_first_order(scale=1.0, options=None, duration=400.0, h=2e-3, v_freq=0.05, v_amp=1.0, plant_gain=7.5,
                       plant_pole=5.0, record_every=50, log_nodes=False, image=None):
    """Figure 5-1 circuit on b/(s+a), circuit and plant integrated jointly by RK4 at ``h``.

    Loop signals at ``scale`` V per unit (theta at 1 V per unit); the reference is a square wave of
    ``v_amp`` units at ``v_freq`` rad/s; ``image``: a :class:`~firmware_py.dac.first_order.FirstOrderImage`
    (default: the TUTSIM constants, lambda 1, alpha 100). Returns (t, theta (m, 2), y (plant units),
    nodes {name: values in units} or None, rail_hits {node: recorded samples at a rail}).
    """
    o = options or analog.AnalogOptions()
    im = image or fo.FirstOrderImage()
    a, b = plant_pole, plant_gain
    z = np.zeros(10)          # [y (plant units), 9 integrator voltages]
    z[8] = im.theta0[0]
    z[9] = im.theta0[1]
    ks = np.zeros((4, 10))
    tmp = np.zeros(10)

    def f(zz, v, out):
        u_v = analog.first_order_derivatives(im, zz[1:], scale * zz[0], scale * v_amp * v, scale, o, out[1:])
        out[0] = -a * zz[0] + b * (u_v / scale)

    n = int(round(duration / h))
    m = n // record_every + 1
    t, th, y = np.zeros(m), np.zeros((m, 2)), np.zeros(m)
    nodes = {k: np.zeros(m) for k in analog.FO_NODES} if log_nodes else None
    hits = {k: 0 for k in analog.FO_NODES}
    nd = {}
    j = 0
    for i in range(n + 1):
        tt = i * h
        v = studies._square(tt, v_freq)
        if i % record_every == 0:
            t[j], th[j], y[j] = tt, z[8:10], z[0]
            analog.first_order_nodes(im, z[1:], scale * z[0], scale * v_amp * v, scale, o, nd)
            for kname, val in nd.items():
                if abs(val) >= o.v_rail * (1 - 1e-9):
                    hits[kname] += 1
                if nodes is not None:
                    nodes[kname][j] = val / scale ** analog.FO_NODES[kname]
            j += 1
        if i == n:
            break
        f(z, v, ks[0]); np.multiply(ks[0], 0.5 * h, out=tmp); tmp += z
        f(tmp, v, ks[1]); np.multiply(ks[1], 0.5 * h, out=tmp); tmp += z
        f(tmp, v, ks[2]); np.multiply(ks[2], h, out=tmp); tmp += z
        f(tmp, v, ks[3])
        z += h / 6 * (ks[0] + 2 * ks[1] + 2 * ks[2] + ks[3])
        np.clip(z[1:], -o.v_rail, o.v_rail, out=z[1:])
    return t[:j], th[:j], y[:j], nodes, hits


#: the Appendix C (SPICE) circuit of Figure 5-1: INTEG 1 MOhm / 1 uF (lambda 1), TFILTER/CFILTER 100 kOhm / 1 uF
#: (alpha 10), UFILTER 500 kOhm / 1 uF (q0 2), SYSTEM 1.5/(0.2 s + 1) = 7.5/(s + 5), reference PULSE period 8 s
FO_CIRCUIT = fo.FirstOrderImage(pstar_pole=1.0, q_pole=2.0, alpha_rad_s=10.0, lam=1.0, theta0=(0.1, 0.1))
FO_PERIOD_S = 8.0
#: reference amplitude (V at 1 V per unit): the thesis's unit square wave on the AD534's 10 V full scale
FO_AMP_V = 10.0
#: amplitude of the SPICE source VV (PULSE -5 V .. 5 V), reported beside
FO_SPICE_AMP_V = 5.0


def first_order_study(options=None, margin=2.0, duration=100.0, h=5e-3, amp_v=FO_AMP_V, series=None):
    """Ch. V.B-D on the analog circuit: rails-free ideal, unscaled (1 V per unit, rails) and scaled runs.

    The circuit is :data:`FO_CIRCUIT` (Appendix C constants) with a square-wave reference of ``amp_v`` V at
    1 V per unit and period :data:`FO_PERIOD_S`. The rails-free run (``v_rail`` 1e9, ideal parts) is the
    f64 reference of the continuous equations and gives the node ranges; :func:`analog_design.loop_scale` turns
    them into the loop scale k (volts per unit; T, C carry k**2). Reports the convergence time (relative theta
    error below 1 % for good) of each and ``scaling_cost_s`` = scaled - rails-free.
    """
    o = options or analog.AnalogOptions()
    w = 2 * math.pi / FO_PERIOD_S
    th_true = np.array(FO_CIRCUIT.theta_true(7.5, 5.0))

    def run(scale, opts, amp, log=False):
        t, th, y, nodes, hits = analog_first_order(scale, opts, duration=duration, h=h, v_freq=w, v_amp=amp,
                                                   record_every=10, log_nodes=log, image=FO_CIRCUIT)
        e = np.linalg.norm(th - th_true, axis=1) / np.linalg.norm(th_true)
        rep = {"volts_per_unit": scale, "theta_final": th[-1].tolist(), "theta_rel_err_true": float(e[-1]),
               "converge_time_s": studies.convergence_time(t, th, th_true),
               "theta_saturated": bool(np.any(np.abs(th) >= o.v_rail * (1 - 1e-9))),
               "y_max": float(np.max(np.abs(y))),
               "rail_hits": {k2: v2 for k2, v2 in hits.items() if v2}, "rail_hits_total": int(sum(hits.values()))}
        rep["failed"] = rep["converge_time_s"] is None
        return rep, t, th, nodes
    free, t0, th0, nodes = run(1.0, dataclasses.replace(o, v_rail=1e9), amp_v, True)
    k = analog_design.loop_scale(nodes, v_rail=o.v_rail, margin=margin)
    free["node_max_v"] = {n2: float(np.max(np.abs(v2))) for n2, v2 in nodes.items()}
    unscaled, t1, th1, _ = run(1.0, o, amp_v)
    scaled, t2, th2, _ = run(k, o, amp_v)
    spice, _, _, _ = run(1.0, o, FO_SPICE_AMP_V)
    if series is not None:
        series.update({"f64 (rails-free circuit)": (t0, th0), "analog unscaled": (t1, th1),
                       f"analog scaled k={k:.3g} V/unit": (t2, th2)})
    ct0, cts = free["converge_time_s"], scaled["converge_time_s"]
    return {REFERENCE: {"theta_final": free["theta_final"], "converge_time_s": ct0, "theta_true": th_true.tolist(),
                    "note": "the circuit equations with ideal parts and no rails"},
            "analog": {"circuit": {"lam": FO_CIRCUIT.lam, "alpha_rad_s": FO_CIRCUIT.alpha_rad_s, "q_pole": FO_CIRCUIT.q_pole,
                                   "period_s": FO_PERIOD_S, "amp_v": amp_v, "h_s": h, "duration_s": duration,
                                   "options": dataclasses.asdict(o)},
                       "rails_free": free, "unscaled": unscaled, "scaled": scaled, "loop_scale_v_per_unit": k,
                       "scaling_cost_s": (cts - ct0) if (ct0 is not None and cts is not None) else None,
                       "spice_source_5v_unscaled": spice}}


def study_accuracy(name, targets=STUDY_TARGETS, word_lengths=None, margin=2.0, integrator="euler",
                   options=None, series=None, **kw):
    """Per-target report of one study against its f64 reference (see the module docstring).

    ``series``: a dict filled with {label: (t, theta)} for the plots.
    """
    if name in ("linear", "pendulum"):
        return _channel_study(name, list(targets), kw, word_lengths, margin, integrator, series)
    if name == "network":
        ref = studies.run_network(**{k: v for k, v in kw.items() if v is not None})
        th_true = np.array(ref.summary["theta_true"])
        out = {"f64": {"theta_final": ref.summary["theta_final"], "theta_true": th_true.tolist(),
                       "settle_time_s": ref.summary["converge_time_s"]}}
        if series is not None:
            series["f64"] = (ref.series["t"], ref.series["theta"])
        for tg in targets:
            if tg == "f32":
                net = hopfield.standalone((0.1, 0.1), dtype=np.float32)
                t_mat = np.array(((-1.0, 0.1), (0.1, -2.0)), np.float32)
                c_vec = np.array((1.0, 0.5), np.float32)
                for _ in range(200):
                    hopfield.update(net, t_mat, c_vec)
                th = np.asarray(net.theta, float)
                out[tg] = {"theta_final": th.tolist(), "theta_rel_err_final": float(np.linalg.norm(th - ref.series["theta"][-1]) / np.linalg.norm(th_true))}
            elif tg == "analog":
                t, th = analog_network(options)
                if series is not None:
                    series[tg] = (t, th)
                e = np.linalg.norm(th - th_true, axis=1) / np.linalg.norm(th_true)
                out[tg] = {"theta_final": th[-1].tolist(), "theta_rel_err_true": float(e[-1]),
                           "within_5pct": bool(np.all(np.abs(th[-1] - th_true) <= 0.05 * np.abs(th_true))),
                           "settle_time_s": studies.convergence_time(t, th, th_true), "thesis_spice": [0.9968, 0.2865],
                           "options": dataclasses.asdict(options or analog.AnalogOptions())}
            else:
                out[tg] = {"available": False, "reason": "the network study has no fixed-point variant (fixed T, C)"}
        return out
    if name == "first-order":
        return first_order_study(options=options, margin=margin, duration=kw.get("duration") or 100.0,
                                 series=series) | {tg: {"available": False, "reason": "the first-order study is the ch. V "
                                                        "analog design (continuous time)"} for tg in targets if tg != "analog"}
    raise ValueError(f"study must be network, first-order, linear or pendulum, not {name!r}")
