"""Continuous-time system identification of a SISO channel (the thesis's GET_MOD.M / FIND_MOD.M idea).

For every plant order N = 1..5 and zero count M < N a transfer function

    y(s)/u(s) = (b_M s^M + ... + b_0) / (s^N + a_{N-1} s^{N-1} + ... + a_0)

is fitted to sampled input/output data, and its simulated response is compared with the data
(mean absolute error, thesis Tables 4-1..4-3). Unlike FIND_MOD.M, which differentiates the sampled data
numerically and runs RLS, the regressors here are *state-variable filtered*: every signal is passed through
the stable filter 1/Lambda(s), Lambda(s) = (s + lambda)^N, so that

    s^N/Lambda y = -sum_k a_k s^k/Lambda y + sum_k b_k s^k/Lambda u

holds exactly for the filtered signals without differentiating noise; the parameters follow by linear least
squares. An optional output-error refinement (``scipy.optimize.least_squares`` on the simulated output,
started from the least-squares fit) follows when that fit is stable.

Data conventions: ``u[k]`` is held constant over [t_k, t_k + Ts) (zero-order hold, as a sampled controller
applies it) and ``y[k]`` is the output sampled at t_k; both are deviations from the operating point and start
from rest (zero initial conditions). The input filters are discretized with a zero-order hold and the output
filters with a first-order hold (the output is continuous).

An unstable fit has infinite error: ``mean_abs_error`` is ``math.inf`` and ``stable`` False (the thesis's
"infinity" entries). Results are plain dicts of floats and lists.
"""
from __future__ import annotations

import math
import warnings

import numpy as np
from scipy import optimize, signal

__all__ = ["svf_filter", "fit_svf", "simulate_tf", "is_stable", "refine_output_error", "fit_model",
           "identify", "model_orders", "first_order_summary"]


def model_orders(n_max: int = 5):
    """All (N, M) with 1 <= N <= n_max and 0 <= M < N, in the thesis's table order."""
    return [(n, m) for n in range(1, n_max + 1) for m in range(n)]


def _lambda_poly(n: int, lam: float) -> np.ndarray:
    return np.real(np.poly(-lam * np.ones(n)))


def svf_filter(x, ts: float, n: int, lam: float, hold: str) -> np.ndarray:
    """Filtered derivatives s^k / Lambda(s) x for k = 0..n, shape (len(x), n + 1).

    Parameters
    ----------
    x : array_like
        Sampled signal.
    ts : float
        Sample interval, s.
    n : int
        Filter order (Lambda = (s + lam)^n).
    lam : float
        Filter pole, rad/s (> 0).
    hold : {"zoh", "foh"}
        Discretization of the filter input.
    """
    lp = _lambda_poly(n, lam)  # [1, l_{n-1}, ..., l_0]
    # controllable canonical form: states xi_k = s^k x_f, k = 0..n-1
    A = np.zeros((n, n))
    A[:-1, 1:] = np.eye(n - 1)
    A[-1, :] = -lp[:0:-1]  # -[l_0, l_1, ..., l_{n-1}]
    B = np.zeros((n, 1))
    B[-1, 0] = 1.0
    C = np.vstack([np.eye(n), A[-1:, :]])  # last output: s^n x_f = x - sum l_k xi_k
    D = np.zeros((n + 1, 1))
    D[-1, 0] = 1.0
    Ad, Bd, Cd, Dd, _ = signal.cont2discrete((A, B, C, D), ts, method=hold)
    x = np.asarray(x, dtype=float)
    out = np.empty((x.size, n + 1))
    for k in range(n + 1):  # each output s^k/Lambda as a discrete transfer function (lfilter runs in C)
        b, a = signal.ss2tf(Ad, Bd, Cd[k:k + 1], Dd[k:k + 1])
        out[:, k] = signal.lfilter(b[0], a, x)
    return out


def fit_svf(u, y, ts: float, n: int, m: int, lam: float):
    """Least-squares fit of an (N, M) model with state-variable filters; returns (num, den) lists."""
    if not (1 <= n and 0 <= m < n):
        raise ValueError(f"need 1 <= N and 0 <= M < N, got N={n}, M={m}")
    if not lam > 0:
        raise ValueError("the state-variable filter pole must be > 0")
    yf = svf_filter(y, ts, n, lam, "foh")
    uf = svf_filter(u, ts, n, lam, "zoh")
    phi = np.hstack([-yf[:, :n], uf[:, :m + 1]])
    target = yf[:, n]
    scale = np.linalg.norm(phi, axis=0)
    scale[scale == 0] = 1.0
    theta, *_ = np.linalg.lstsq(phi / scale, target, rcond=None)
    theta = theta / scale
    a = theta[:n]
    b = theta[n:]
    den = [1.0] + [float(v) for v in a[::-1]]
    num = [float(v) for v in b[::-1]]
    return num, den


def is_stable(den) -> bool:
    """All roots of ``den`` strictly in the open left half plane."""
    r = np.roots(np.asarray(den, dtype=float))
    return bool(np.all(np.isfinite(r)) and np.all(r.real < 0.0))


def simulate_tf(num, den, u, ts: float) -> np.ndarray:
    """Response of num/den to the zero-order-held input ``u`` from rest, sampled at the input instants.

    The model is discretized exactly (zero-order hold, via the state-space form) and run as second-order
    sections, which stays accurate for high orders with slow poles.
    """
    num = np.atleast_1d(np.asarray(num, float))
    den = np.atleast_1d(np.asarray(den, float))
    A, B, C, D = signal.tf2ss(num, den)
    Ad, Bd, Cd, Dd, _ = signal.cont2discrete((A, B, C, D), ts, method="zoh")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", signal.BadCoefficients)
        z, p, k = signal.ss2zpk(Ad, Bd, Cd, Dd)
    sos = signal.zpk2sos(z, p, k)  # pads zeros at z = 0 up to the pole count: undo that advance below
    y = signal.sosfilt(sos, np.asarray(u, dtype=float))
    delay = len(p) - len(z)
    if delay > 0:
        y[delay:] = y[:-delay].copy()
        y[:delay] = 0.0
    return y


def _mae(num, den, u, y, ts):
    if not is_stable(den):
        return math.inf
    e = np.asarray(y, float) - simulate_tf(num, den, u, ts)
    v = float(np.mean(np.abs(e)))
    return v if math.isfinite(v) else math.inf


def refine_output_error(u, y, ts: float, num, den, max_nfev: int = 100, stabilize: bool = False):
    """Output-error refinement: minimise sum (y - simulated)^2 over the coefficients.

    An unstable start is returned unchanged, unless ``stabilize`` mirrors its right-half-plane poles into
    the left half plane first (off by default: such starts are far from the data and the fits are poor and
    slow). Returns (num, den): stable and better in mean absolute error, or the start unchanged.
    """
    num = np.asarray(num, float)
    den = np.asarray(den, float)
    num0, den0 = num.copy(), den.copy()
    if not is_stable(den):
        if not stabilize:
            return [float(v) for v in num0], [float(v) for v in den0]
        # start from the fit with its right-half-plane poles mirrored into the left half plane
        r = np.roots(den)
        r = np.where(r.real >= 0.0, -np.abs(r.real) - 1e-3 + 1j * r.imag, r)
        den = np.real(np.poly(r))
    n = den.size - 1
    y = np.asarray(y, float)
    u = np.asarray(u, float)
    big = 1e3 * max(1e-12, float(np.abs(y).max())) * np.ones_like(y)
    p0 = np.concatenate([den[1:], num])
    pscale = np.maximum(np.abs(p0), 1e-6)

    def unpack(z):
        p = z * pscale
        return np.concatenate([[1.0], p[:n]]), p[n:]

    def resid(z):
        d, b = unpack(z)
        if not is_stable(d):
            return big
        r = simulate_tf(b, d, u, ts) - y
        return r if np.all(np.isfinite(r)) else big

    e0 = _mae(num0, den0, u, y, ts)
    try:
        sol = optimize.least_squares(resid, np.ones_like(p0), method="trf", x_scale="jac", max_nfev=max_nfev)
    except (ValueError, np.linalg.LinAlgError):
        return list(num), list(den)
    d, b = unpack(sol.x)
    if is_stable(d) and _mae(b, d, u, y, ts) < e0:  # keep it only if the reported error improves
        return [float(v) for v in b], [float(v) for v in d]
    return [float(v) for v in num0], [float(v) for v in den0]


def fit_model(u, y, ts: float, n: int, m: int, lam: float, refine: bool = True) -> dict:
    """One (N, M) model: SVF least squares, optional output-error refinement, simulated error.

    Returns
    -------
    dict
        ``N``, ``M``, ``num``, ``den`` (lists, highest power first, den monic), ``mean_abs_error``
        (float; ``math.inf`` when unstable), ``stable`` (bool), ``refined`` (bool), ``dc_gain``
        (num(0)/den(0); nan if den(0) = 0), ``poles`` (list of [re, im]), ``ls_mean_abs_error`` (of the
        state-variable-filter least-squares fit before refinement; inf if that fit is unstable).
    """
    num, den = fit_svf(u, y, ts, n, m, lam)
    ls_mae = _mae(num, den, u, y, ts)
    refined = False
    if refine and math.isfinite(ls_mae):  # an unstable least-squares fit stays infinite (thesis tables)
        num2, den2 = refine_output_error(u, y, ts, num, den)
        refined = (num2 != list(num)) or (den2 != list(den))
        num, den = num2, den2
    mae = _mae(num, den, u, y, ts)
    dc = num[-1] / den[-1] if den[-1] != 0 else math.nan
    return {
        "N": n, "M": m, "num": [float(v) for v in num], "den": [float(v) for v in den],
        "mean_abs_error": mae, "stable": math.isfinite(mae), "refined": refined, "dc_gain": float(dc),
        "ls_mean_abs_error": ls_mae,
        "poles": [[float(p.real), float(p.imag)] for p in np.roots(den)],
    }


def identify(u, y, ts: float, orders=None, lam: float = 0.5, refine: bool = True) -> list:
    """Fit every model in ``orders`` (default :func:`model_orders` (5)); list of :func:`fit_model` dicts."""
    u = np.asarray(u, float)
    y = np.asarray(y, float)
    if u.shape != y.shape or u.ndim != 1 or u.size < 10:
        raise ValueError("u and y must be 1-D arrays of equal length (>= 10 samples)")
    if not (np.all(np.isfinite(u)) and np.all(np.isfinite(y))):
        raise ValueError("identification data must be finite")
    if not ts > 0:
        raise ValueError("sample interval must be > 0")
    orders = model_orders(5) if orders is None else orders
    return [fit_model(u, y, ts, n, m, lam, refine) for n, m in orders]


def first_order_summary(results: list) -> dict:
    """The (N, M) = (1, 0) entry as ``{num, den, dc_gain}``."""
    for r in results:
        if r["N"] == 1 and r["M"] == 0:
            return {"num": list(r["num"]), "den": list(r["den"]), "dc_gain": r["dc_gain"]}
    raise ValueError("no first-order (N=1, M=0) model in the results")
