"""Figures of the single-channel studies (thesis Figures 4-2..4-6, 5-2, 5-4)."""
from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

__all__ = ["plot_study"]


def plot_study(result, path: str) -> None:
    """Write the study's figure to ``path`` (PNG): output vs reference model, control, theta vs time."""
    s, d = result.summary, result.series
    t = d["t"]
    if s["study"] == "network":
        fig, ax = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
        for i in range(d["theta"].shape[1]):
            ax[0].plot(t, d["theta"][:, i], label=f"V{i + 1}")
            ax[0].axhline(s["theta_true"][i], ls=":", c="k", lw=0.8)
        ax[0].set_ylabel("network output V")
        ax[0].legend()
        ax[0].set_title("Two-neuron Hopfield network (eq. 5-12); dotted: -T^-1 C")
        if "energy" in d:
            ax[1].plot(t, d["energy"])
        ax[1].set_ylabel("energy E (eq. 3-4)")
        ax[1].set_xlabel("time (s)")
    else:
        fig, ax = plt.subplots(3, 1, figsize=(9, 9), sharex=True)
        ax[0].plot(t, d["y"], label="plant output y")
        ax[0].plot(t, d["y_model"], "--", label="reference model y_m")
        ax[0].plot(t, d["v"], ":", lw=0.8, label="reference v")
        ax[0].set_ylabel("output")
        ax[0].legend(loc="upper right")
        ax[0].set_title(f"{s['study']} study: estimator {s['params'].get('estimator', 'hopfield')}, "
                        f"lambda {s['params'].get('lam')}")
        big = max(abs(v) for v in d["y_model"]) if len(d["y_model"]) else 1.0
        if s["max_abs_output"] > 20 * max(big, 1e-9):
            ax[0].set_yscale("symlog", linthresh=max(big, 1e-3) * 2)
        ax[1].plot(t, d["u"])
        ax[1].set_ylabel("control u")
        for i in range(d["theta"].shape[1]):
            ax[2].plot(t, d["theta"][:, i], label=f"theta{i + 1}")
        ax[2].set_ylabel("theta")
        if d["theta"].shape[1] > 3:
            ax[2].set_yscale("symlog", linthresh=1.0)
        ax[2].set_xlabel("time (s)")
        ax[2].legend(ncol=4, fontsize=8)
    for a in ax:
        a.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
