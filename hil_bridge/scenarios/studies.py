"""The thesis's single-channel studies, run in-process (ch. III.F, IV.B, IV.C, V.A, V.C).

Each ``run_*`` returns a :class:`StudyResult`: the JSON summary the CLI prints and the time series
its plot needs. Summary keys: ``study``, ``theta_final``, ``theta_true``, ``converge_time_s`` (the last
time ||theta - theta_true|| / ||theta_true|| exceeded 5 %, None if it never fell below 5 %),
``max_abs_output``, ``tracking_err_max_last`` (max |y - y_model| over the last 20 % of the run),
``theta_rel_err_final``, ``settle_time_s`` (as ``converge_time_s`` but against the run's own final
theta: when the estimate stopped moving, useful where the plant is nonlinear), ``wall_time_s`` and ``params`` (everything the run used).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from firmware_py import dac
from firmware_py.dac import first_order as fo
from firmware_py.design import ChannelSpec, build_image, find_hk
from firmware_py.estimators import hopfield
from sim_plant.linear_plants import InvertedPendulum, depth_model_tf, first_order_plant, linear_depth_plant

__all__ = ["StudyResult", "run_network", "run_first_order", "run_linear", "run_pendulum", "STUDIES",
           "convergence_time", "DEFAULTS"]

CONVERGED_REL = 0.05


@dataclass
class StudyResult:
    """Summary (JSON-ready) and series (numpy arrays keyed by name) of one study run."""

    summary: dict
    series: dict = field(default_factory=dict)


def convergence_time(t: np.ndarray, theta: np.ndarray, theta_true: np.ndarray, rel: float = CONVERGED_REL):
    """Last time the relative parameter error exceeded ``rel``; None if it ends above ``rel``; 0 if never above."""
    err = np.linalg.norm(theta - theta_true[None, :], axis=1) / np.linalg.norm(theta_true)
    if err[-1] > rel:
        return None
    above = np.flatnonzero(err > rel)
    return float(t[above[-1]]) if above.size else 0.0


def _square(t, freq_rad_s, amp=1.0):
    # sign(sin(w t)) with sign(0) = +1 so the square wave starts high (as the thesis's plots)
    s = math.sin(freq_rad_s * t)
    return amp if s >= 0 else -amp


def _summary(study, t, theta, theta_true, y, y_model, params, wall, extra=None):
    n_last = max(1, int(round(0.2 * len(t))))
    track = None if y_model is None else float(np.max(np.abs(y[-n_last:] - y_model[-n_last:])))
    rel_final = float(np.linalg.norm(theta[-1] - theta_true) / np.linalg.norm(theta_true))
    d = {
        "study": study,
        "theta_final": [float(v) for v in theta[-1]],
        "theta_true": [float(v) for v in theta_true],
        "theta_rel_err_final": rel_final,
        "converge_time_s": convergence_time(t, theta, theta_true),
        "settle_time_s": convergence_time(t, theta, theta[-1]) if np.linalg.norm(theta[-1]) > 0 else None,
        "max_abs_output": float(np.max(np.abs(y))),
        "tracking_err_max_last": track,
        "wall_time_s": wall,
        "params": params,
    }
    if extra:
        d.update(extra)
    return d


DEFAULTS = {
    "network": dict(lam=1.0, ts=0.1, duration=20.0, neuron="linear", integrator="exact", estimator="hopfield",
                    maxval=math.inf, substeps=10),
    "first-order": dict(lam=10.0, ts=0.01, duration=200.0, alpha=100.0, neuron="linear", integrator="rk4",
                        estimator="hopfield", maxval=math.inf, substeps=1),
    "linear": dict(lam=1.0, ts=0.1, duration=100.0, alpha=1.0, neuron="linear", integrator="exact",
                   estimator="hopfield", maxval=math.inf, substeps=10, gp_beta=0.2, speed=3.0, rls_p0=1e4),
    "pendulum": dict(lam=16e10, ts=0.02, duration=100.0, alpha=1.0, neuron="linear", integrator="exact",
                     estimator="hopfield", maxval=math.inf, substeps=10, gp_beta=0.5, rls_p0=1e12),
}


def _network_rls(t_mat, c_vec, theta0, duration, ts, rls_p0):
    """RLS on data whose information matrix is -T and cross term C: the same least-squares problem.

    With -T = L L' (Cholesky), the samples phi_i = L[:, i], x_i = (L^-1 C)_i give sum phi phi' = -T and
    sum x phi = C, so least squares on them has the network's equilibrium -T^-1 C as its solution.
    """
    from types import SimpleNamespace
    from firmware_py.estimators import rls
    chol = np.linalg.cholesky(-t_mat)
    xs = np.linalg.solve(chol, c_vec)
    image = SimpleNamespace(n_params=len(theta0), theta0=np.array(theta0, float), rls_forget=1.0,
                            spec=SimpleNamespace(rls_p0=rls_p0))
    st = rls.init(image)
    n = int(round(duration / ts))
    th = np.zeros((n + 1, len(theta0)))
    th[0] = st.theta
    for k in range(1, n + 1):
        i = (k - 1) % len(theta0)
        rls.update(st, None, None, chol[:, i].copy(), float(xs[i]))
        th[k] = st.theta
    return th


def run_network(lam=1.0, ts=0.1, duration=20.0, neuron="linear", integrator="exact", maxval=math.inf,
                substeps=10, t_mat=((-1.0, 0.1), (0.1, -2.0)), c_vec=(1.0, 0.5), theta0=(0.1, 0.1),
                estimator="hopfield", rls_p0=1e6, **_):
    """Two-neuron network with fixed T, C (eq. 5-12); settles at -T^-1 C = [1.0302, 0.3015] (eq. 5-13)."""
    t_mat = np.array(t_mat, float)
    c_vec = np.array(c_vec, float)
    if estimator == "rls":
        w0 = time.perf_counter()
        th = _network_rls(t_mat, c_vec, theta0, duration, ts, rls_p0)
        wall = time.perf_counter() - w0
        t = np.arange(th.shape[0]) * ts
        theta_true = -np.linalg.solve(t_mat, c_vec)
        params = dict(estimator="rls", rls_p0=rls_p0, ts=ts, duration=duration, T=t_mat.tolist(), C=c_vec.tolist(),
                      theta0=list(theta0))
        return StudyResult(_summary("network", t, th, theta_true, th, None, params, wall), {"t": t, "theta": th})
    net = hopfield.standalone(theta0, lam=lam, neuron=neuron, maxval=maxval, integrator=integrator,
                              substeps=substeps, ts_s=ts)
    n = int(round(duration / ts))
    t = np.arange(n + 1) * ts
    th = np.zeros((n + 1, len(theta0)))
    en = np.zeros(n + 1)
    th[0] = net.theta
    en[0] = hopfield.energy(net, t_mat, c_vec)
    w0 = time.perf_counter()
    for k in range(1, n + 1):
        hopfield.update(net, t_mat, c_vec)
        th[k] = net.theta
        en[k] = hopfield.energy(net, t_mat, c_vec)
    wall = time.perf_counter() - w0
    theta_true = -np.linalg.solve(t_mat, c_vec)
    params = dict(lam=lam, ts=ts, duration=duration, neuron=neuron, integrator=integrator, maxval=_j(maxval),
                  substeps=substeps, T=t_mat.tolist(), C=c_vec.tolist(), theta0=list(theta0), estimator="hopfield")
    s = _summary("network", t, th, theta_true, th, None, params, wall,
                 {"energy_final": float(en[-1]), "energy_max_increase": float(max(0.0, np.max(np.diff(en))))})
    return StudyResult(s, {"t": t, "theta": th, "energy": en})


def _j(v):
    return None if isinstance(v, float) and math.isinf(v) else v


def run_first_order(lam=10.0, ts=0.01, duration=200.0, alpha=100.0, v_freq=0.05, plant_gain=7.5, plant_pole=5.0,
                    pstar_pole=1.0, q_pole=2.0, theta0=(0.1, 0.1), estimator="hopfield", rls_p0=100.0, **_):
    """Ch. V two-neuron controller on 7.5/(s+5): plant and controller integrated jointly with RK4 at ``ts``.

    The loop is continuous (an analog circuit): u is an algebraic function of the states, so the
    closed loop is one ODE; halving ``ts`` must not change the result (tested).
    Default lambda is 10 (the TUTSIM run used 1): every element of theta is then within 1 % of
    [1/b, a/b] after 200 s; with lambda 1 that takes about 800 s (measured: 0.47 % at 800 s, 1.3 % at 600 s).
    """
    image = fo.FirstOrderImage(pstar_pole=pstar_pole, q_pole=q_pole, alpha_rad_s=alpha, lam=lam, theta0=tuple(theta0),
                               estimator=estimator, rls_p0=rls_p0)
    plant = first_order_plant(ts_s=ts, gain=plant_gain, pole=plant_pole)
    a, b = plant_pole, plant_gain
    z = np.zeros(10)          # [y, controller states]
    z[1 + 7], z[1 + 8] = theta0
    if estimator == "rls":
        z[1 + 2] = z[1 + 4] = rls_p0
    ks = np.zeros((4, 10))
    tmp = np.zeros(10)
    ym = 0.0

    def f(zz, v, out):
        u = fo.derivatives(image, zz[1:], zz[0], v, out[1:])
        out[0] = -a * zz[0] + b * u
        return u

    n = int(round(duration / ts))
    t = np.arange(n + 1) * ts
    th = np.zeros((n + 1, 2)); y = np.zeros(n + 1); u_s = np.zeros(n + 1); y_m = np.zeros(n + 1); v_s = np.zeros(n + 1)
    th[0] = theta0
    w0 = time.perf_counter()
    for k in range(n + 1):
        v = _square(t[k], v_freq)
        v_s[k] = v
        y[k] = z[0]; y_m[k] = ym; th[k] = z[8:10]
        u_s[k] = fo.control(image, z[1:], z[0], v)
        if k == n:
            break
        f(z, v, ks[0])
        np.multiply(ks[0], 0.5 * ts, out=tmp); tmp += z
        f(tmp, v, ks[1])
        np.multiply(ks[1], 0.5 * ts, out=tmp); tmp += z
        f(tmp, v, ks[2])
        np.multiply(ks[2], ts, out=tmp); tmp += z
        f(tmp, v, ks[3])
        z += ts / 6 * (ks[0] + 2 * ks[1] + 2 * ks[2] + ks[3])
        # reference model y' = -p* y + v, exact over the step (v held)
        e = math.exp(-pstar_pole * ts)
        ym = e * ym + (1 - e) / pstar_pole * v
    wall = time.perf_counter() - w0
    theta_true = np.array(image.theta_true(plant_gain, plant_pole))
    params = dict(lam=lam, ts=ts, duration=duration, alpha=alpha, v_freq=v_freq, plant=f"{plant_gain}/(s+{plant_pole})",
                  pstar_pole=pstar_pole, q_pole=q_pole, theta0=list(theta0), estimator=estimator,
                  rls_p0=rls_p0 if estimator == "rls" else None)
    s = _summary("first-order", t, th, theta_true, y, y_m, params, wall)
    return StudyResult(s, {"t": t, "theta": th, "y": y, "y_model": y_m, "u": u_s, "v": v_s})


def _channel_run(study, plant, spec, v_fun, n, theta_true, params, progress=None):
    image = build_image(spec)
    st = dac.init(image)
    t = np.arange(n + 1) * spec.ts_s
    th = np.zeros((n + 1, image.n_params)); y = np.zeros(n + 1); u_s = np.zeros(n + 1); y_m = np.zeros(n + 1)
    v_s = np.zeros(n + 1)
    w0 = time.perf_counter()
    for k in range(n + 1):
        yk = plant.measure()
        v = v_fun(t[k])
        u = dac.step(st, yk, v)
        y[k] = plant.output(); y_m[k] = st.y_model; th[k] = st.theta; u_s[k] = u; v_s[k] = v
        if not math.isfinite(y[k]) or abs(y[k]) > 1e12:
            # diverged: stop, report what happened so far
            t, th, y, u_s, y_m, v_s = t[:k + 1], th[:k + 1], y[:k + 1], u_s[:k + 1], y_m[:k + 1], v_s[:k + 1]
            break
        if k < n:
            plant.step(u)
        if progress and k % 1000 == 0:
            progress(k, n)
    wall = time.perf_counter() - w0
    extra = {"gp_bound_hits": st.gp_bound_hits, "input_rejects": st.input_rejects,
             "hopfield_stability_max": getattr(st.est, "stab_max", None),
             "hopfield_stability_violations": getattr(st.est, "stab_violations", None),
             "saturated_ticks_fraction": float(np.mean((u_s >= spec.u_max) | (u_s <= spec.u_min)))}
    s = _summary(study, t, th, theta_true, y, y_m, params, wall, extra)
    return StudyResult(s, {"t": t, "theta": th, "y": y, "y_model": y_m, "u": u_s, "v": v_s})


def _spec_common(kw):
    return dict(lam=kw["lam"], neuron=kw["neuron"], integrator=kw["integrator"], estimator=kw["estimator"],
                maxval=kw["maxval"], substeps=kw["substeps"], alpha_rad_s=kw["alpha"], ts_s=kw["ts"],
                rls_p0=kw["rls_p0"], rls_forget=kw.get("rls_forget"))


def run_linear(progress=None, **kw):
    """Linear depth model (eq. 4-4; HOPINIT.M/HOPPROB4.M): N=3, M=0, p* Butterworth(3, 1), q Butterworth(3, 2)."""
    p = dict(DEFAULTS["linear"]); p.update({k: v for k, v in kw.items() if v is not None})
    num, den = depth_model_tf(p["speed"])
    spec = ChannelSpec(n_order=3, m_zeros=0, ref_bw_rad_s=1.0, obs_bw_rad_s=2.0, theta0=(0.1,) * 7,
                       model_num=tuple(num), model_den=tuple(den),
                       gp_beta=None if p.get("no_gp_bound") else p["gp_beta"], **_spec_common(p))
    plant = linear_depth_plant(ts_s=p["ts"], depth0_ft=1.0, speed_fps=p["speed"], noise_std=p.get("noise", 0.0) or 0.0,
                               seed=p.get("seed"))
    image = build_image(spec)
    theta_true = find_hk(den, num, image.pstar, image.q).theta
    n = int(round(p["duration"] / p["ts"]))
    params = {k: _j(v) for k, v in p.items()}
    return _channel_run("linear", plant, spec, lambda t: _square(t, 0.2), n, theta_true, params, progress)


def run_pendulum(progress=None, **kw):
    """Inverted pendulum (eq. 4-5; PEND.M): N=2, M=0, p* Butterworth(2, 1), q Butterworth(2, 4), |u| <= 30."""
    p = dict(DEFAULTS["pendulum"]); p.update({k: v for k, v in kw.items() if v is not None})
    plant = InvertedPendulum(ts_s=p["ts"], y0_rad=0.01, u_min=-30.0, u_max=30.0,
                             noise_std=p.get("noise", 0.0) or 0.0, seed=p.get("seed"))
    num, den = plant.linearization()
    spec = ChannelSpec(n_order=2, m_zeros=0, ref_bw_rad_s=1.0, obs_bw_rad_s=4.0, theta0=(0.1,) * 5,
                       model_num=tuple(num), model_den=tuple(den),
                       gp_beta=None if p.get("no_gp_bound") else p["gp_beta"], u_min=-30.0, u_max=30.0,
                       **_spec_common(p))
    image = build_image(spec)
    theta_true = find_hk(den, num, image.pstar, image.q).theta
    n = int(round(p["duration"] / p["ts"]))
    params = {k: _j(v) for k, v in p.items()}
    return _channel_run("pendulum", plant, spec, lambda t: _square(t, 0.5, 0.1), n, theta_true, params, progress)


STUDIES = {"network": run_network, "first-order": run_first_order, "linear": run_linear, "pendulum": run_pendulum}
