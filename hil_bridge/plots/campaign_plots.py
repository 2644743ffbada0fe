"""Figures of a Monte Carlo campaign (matplotlib Agg): metric distributions, drivers, XY tracks."""
from __future__ import annotations

import os

import numpy as np

__all__ = ["plot_campaign", "plot_metrics", "plot_drivers", "plot_tracks"]

_OK, _FAIL = "C0", "C3"


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def plot_metrics(df, metrics, path: str) -> str:
    """Histogram (bars) and empirical CDF (line, right axis) of each metric; failures stacked in red."""
    plt = _plt()
    metrics = [m for m in metrics if m in df and np.isfinite(df[m].astype(float)).any()]
    n = max(1, len(metrics))
    cols = min(3, n)
    rows = (n + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.2 * rows), squeeze=False)
    for ax, m in zip(axes.flat, metrics):
        v = df[m].astype(float).to_numpy()
        fin = np.isfinite(v)
        failed = df["failed"].to_numpy(bool)
        bins = np.histogram_bin_edges(v[fin], bins=30)
        ax.hist([v[fin & ~failed], v[fin & failed]], bins=bins, stacked=True, color=[_OK, _FAIL],
                label=["ok", "failed"])
        ax.set_xlabel(m)
        ax.set_ylabel("runs")
        ax2 = ax.twinx()
        s = np.sort(v[fin])
        ax2.plot(s, np.arange(1, len(s) + 1) / len(s), color="k", lw=1)
        ax2.set_ylim(0, 1)
        ax2.set_ylabel("CDF")
        miss = int((~fin).sum())
        ax.set_title(f"{m}" + (f" ({miss} not finite / none)" if miss else ""), fontsize=9)
    for ax in list(axes.flat)[len(metrics):]:
        ax.axis("off")
    axes.flat[0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def plot_drivers(df, ranked: dict, path: str, per_metric: int = 3) -> str:
    """Each headline metric against the draws with the largest |Spearman rho| (failures in red)."""
    plt = _plt()
    items = [(m, d) for m, d in ranked.items() if d]
    rows = max(1, len(items))
    fig, axes = plt.subplots(rows, per_metric, figsize=(4 * per_metric, 3 * rows), squeeze=False)
    failed = df["failed"].to_numpy(bool)
    for i, (m, ds) in enumerate(items):
        for j in range(per_metric):
            ax = axes[i][j]
            if j >= len(ds):
                ax.axis("off")
                continue
            name, rho = ds[j]
            x, y = df[name].astype(float).to_numpy(), df[m].astype(float).to_numpy()
            ax.scatter(x[~failed], y[~failed], s=6, color=_OK, alpha=0.6)
            ax.scatter(x[failed], y[failed], s=8, color=_FAIL, alpha=0.8)
            ax.set_xlabel(name, fontsize=8)
            ax.set_ylabel(m, fontsize=8)
            ax.set_title(f"Spearman rho {rho:+.2f}", fontsize=9)
    if not items:
        axes[0][0].text(0.5, 0.5, "no dispersed draw varies", ha="center")
        for ax in axes.flat:
            ax.axis("off")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def plot_tracks(rows, path: str, sample: int = 100, nominal_xy=None) -> str:
    """Spaghetti plot: XY tracks of up to ``sample`` runs that did not fail and up to ``sample`` that did.

    The tracks are the rows' decimated ``_track_x_ft`` / ``_track_y_ft``; the sample is the lowest run
    ids (the draws are independent of the run id, so it is a random sample).
    """
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 6))
    rows = sorted((r for r in rows if "_track_x_ft" in r), key=lambda r: r["run_id"])
    ok = [r for r in rows if not r["failed"]][:sample]
    bad = [r for r in rows if r["failed"]][:sample]
    for group, color, label in ((ok, _OK, "ok"), (bad, _FAIL, "failed")):
        for k, r in enumerate(group):
            ax.plot(r["_track_y_ft"], r["_track_x_ft"], color=color, lw=0.6, alpha=0.5,
                    label=f"{label} ({len(group)} shown)" if k == 0 else None)
    if nominal_xy is not None:
        ax.plot(nominal_xy[:, 1], nominal_xy[:, 0], color="k", lw=1.2, label="nominal")
    ax.set_xlabel("y east (ft)")
    ax.set_ylabel("x north (ft)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(fontsize=8)
    ax.set_title("XY tracks")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def plot_campaign(df, rows, ranked: dict, out_dir: str, metrics, nominal_xy=None) -> list:
    """metrics.png, drivers.png and tracks.png in ``out_dir``; returns the paths."""
    return [plot_metrics(df, metrics, os.path.join(out_dir, "metrics.png")),
            plot_drivers(df, ranked, os.path.join(out_dir, "drivers.png")),
            plot_tracks(rows, os.path.join(out_dir, "tracks.png"), nominal_xy=nominal_xy)]
