"""Figures of the accuracy command: mission tracks, position divergence, word-length sweep; study theta."""
from __future__ import annotations

import math

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from firmware_py.targets.registry import REFERENCE, get_target, target_names  # noqa: E402

__all__ = ["plot_mission_accuracy", "plot_study_accuracy"]

#: line styles in the registry's order of the Python targets: the reference (f64) bold black, then the others
_STYLES = (dict(c="k", lw=2.4, ls="-"), dict(c="tab:blue", lw=1.3, ls="--"), dict(c="tab:green", lw=1.3, ls="-."),
           dict(c="tab:orange", lw=1.3, ls=":"), dict(c="tab:red", lw=1.3, ls="-"))
_STYLE = dict(zip(target_names(native=False), _STYLES))


def _style(name, i):
    if name in _STYLE:
        return _STYLE[name]
    return dict(c=f"C{(i + 4) % 10}", lw=1.2, ls="-")


def plot_mission_accuracy(report: dict, series: dict, path: str, tol_ft: float = 2.0) -> None:
    """Write the mission figure to ``path`` (PNG).

    Panels: XY track of f64 and each target overlaid; 3-D position divergence from f64 vs time (log scale);
    the word-length sweep (max position divergence vs fixed-point word bits, log scale, tolerance line).

    Parameters
    ----------
    report : dict
        :func:`hil_bridge.scenarios.accuracy.mission_accuracy` result.
    series : dict
        {target: {'t', 'x', 'y', 'z'}} filled by the same call (``series=``).
    path : str
    tol_ft : float
        Position tolerance drawn on the sweep.
    """
    fig, ax = plt.subplots(1, 3, figsize=(17, 5.6), gridspec_kw={"width_ratios": [1.15, 1.0, 0.9]})
    ref = series.get("f64")
    names = [k for k in series if k != "f64"]
    for i, name in enumerate(["f64"] + names):
        d = series.get(name)
        if d is None:
            continue
        st = _style(name, i)
        ax[0].plot(d["y"], d["x"], label=name, **st)
    if ref is not None:
        ax[0].plot(ref["y"][0], ref["x"][0], "ko", ms=6)
    ax[0].set_xlabel("east y (ft)")
    ax[0].set_ylabel("north x (ft)")
    ax[0].set_title("XY track (dot: start)")
    ax[0].set_aspect("equal", adjustable="datalim")
    ax[0].grid(alpha=0.3)
    ax[0].legend(loc="best", fontsize=9)
    floor = 1e-6
    if ref is not None:
        for i, name in enumerate(names):
            d = series[name]
            k = min(len(d["x"]), len(ref["x"]))
            div = np.sqrt((d["x"][:k] - ref["x"][:k]) ** 2 + (d["y"][:k] - ref["y"][:k]) ** 2
                          + (d["z"][:k] - ref["z"][:k]) ** 2)
            ax[1].semilogy(ref["t"][:k], np.maximum(div, floor), label=f"{name} (max {np.max(div):.3g} ft)",
                           **_style(name, i + 1))
    ax[1].axhline(tol_ft, c="gray", ls="--", lw=1, label=f"{tol_ft:g} ft")
    ax[1].set_ylim(bottom=floor)
    ax[1].set_xlabel("time (s)")
    ax[1].set_ylabel("|position - f64 position| (ft)")
    ax[1].set_title("Position divergence from f64")
    ax[1].grid(alpha=0.3, which="both")
    ax[1].legend(loc="lower right", fontsize=9)
    sw = report.get("word_length_sweep")
    if sw and sw.get("rows"):
        rows = [r for r in sw["rows"] if r.get("position_div_ft") is not None]
        w = [r["word_bits"] for r in rows]
        dv = [max(r["position_div_ft"], floor) if math.isfinite(r["position_div_ft"]) else np.nan for r in rows]
        ax[2].semilogy(w, dv, "o-", c="tab:purple", label="fxW")
        ax[2].axhline(sw.get("tol_ft", tol_ft), c="gray", ls="--", lw=1, label=f"tolerance {sw.get('tol_ft', tol_ft):g} ft")
        best = sw.get("min_word_bits_within_tol")
        if best is not None:
            ax[2].axvline(best, c="tab:green", ls=":", lw=1.2, label=f"smallest within tolerance: {best} bits")
        for name in (n for n in _STYLE if n != REFERENCE and not get_target(n).is_fixed):   # f32, analog
            r = report.get(name)
            if isinstance(r, dict) and r.get("position_div_ft") is not None:
                ax[2].axhline(max(r["position_div_ft"], floor), **{**_style(name, 0), "ls": "-.", "lw": 1.0},
                              label=f"{name}: {r['position_div_ft']:.3g} ft")
        ax[2].set_xlabel("fixed-point word length (bits)")
        ax[2].set_xticks(w if len(w) <= 12 else w[::2])
        ax[2].legend(loc="lower left", fontsize=8)
    else:
        ax[2].text(0.5, 0.5, "no word-length sweep\n(--word-lengths A:B)", ha="center", va="center",
                   transform=ax[2].transAxes)
    ax[2].set_ylabel("max position divergence (ft)")
    ax[2].set_title("Word-length sweep")
    ax[2].grid(alpha=0.3, which="both")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_study_accuracy(series: dict, path: str, title: str = "", theta_true=None) -> None:
    """Write theta vs time per target to ``path`` (PNG): one panel per parameter (at most 7).

    Parameters
    ----------
    series : dict
        {label: (t, theta (n, p))} from :func:`hil_bridge.scenarios.accuracy.study_accuracy` (``series=``).
    path : str
    title : str
    theta_true : sequence of float, optional
        Drawn as dotted lines.
    """
    p = max(np.asarray(th).shape[1] for _, th in series.values())
    p = min(p, 7)
    fig, ax = plt.subplots(p, 1, figsize=(10, 2.4 * p + 1.2), sharex=True, squeeze=False)
    ax = ax[:, 0]
    for i, (name, (t, th)) in enumerate(series.items()):
        th = np.asarray(th)
        key = name.split()[0]
        st = _style(key, i)
        if key == "analog" and "scaled" in name and "unscaled" not in name:
            st = dict(st, c="tab:purple")
        for j in range(min(p, th.shape[1])):
            ax[j].plot(t, th[:, j], label=name if j == 0 else None, **st)
    ref = next(iter(series.values()))[1]
    for j in range(p):
        big = max(float(np.nanmax(np.abs(np.asarray(th)[:, j]))) for _, th in series.values() if np.asarray(th).shape[1] > j)
        span = float(np.nanmax(np.abs(np.asarray(ref)[:, j]))) if np.asarray(ref).shape[1] > j else big
        if big > 10 * max(span, 1e-12):
            ax[j].set_yscale("symlog", linthresh=max(span, 1e-6))     # a saturated target beside converging ones
        if theta_true is not None and j < len(theta_true):
            ax[j].axhline(theta_true[j], c="gray", ls=":", lw=1)
        ax[j].set_ylabel(f"theta{j + 1}")
        ax[j].grid(alpha=0.3)
    ax[0].legend(loc="best", fontsize=9)
    ax[0].set_title(title or "theta vs time per target")
    ax[-1].set_xlabel("time (s)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
