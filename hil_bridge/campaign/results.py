"""Campaign results: the table of rows (Parquet and CSV, keyed and sorted by run id) and summary.json.

The summary holds, per numeric column, the count of finite values, mean, min, max and the percentiles
:data:`PERCENTILES`; the failure rate with its 95 % Wilson score interval (:func:`wilson_interval`); counts
(runs, failed, per failure reason, failsafe, unresolved, non-finite); the failure rate per target and per
estimator when the campaign has more than one; and the draws that explain each headline metric most,
ranked by the absolute Spearman rank correlation (:func:`drivers`).
"""
from __future__ import annotations

import math
import os

import numpy as np

__all__ = ["rows_equal", "rows_frame", "write_table", "summarize", "wilson_interval", "drivers", "write_summary",
           "PERCENTILES", "HEADLINE_METRICS", "Z95"]

#: percentiles of every metric in summary.json
PERCENTILES = (5, 25, 50, 75, 95)
#: two-sided 95 % normal quantile
Z95 = 1.959963984540054
#: the metrics whose drivers are ranked and plotted
HEADLINE_METRICS = ("range_mean_ft", "range_max_after_resolve_ft", "cross_track_max_ft", "depth_err_mean_ft",
                    "resolve_time_s", "divergence_max_ft")


def _same(x, y) -> bool:
    if isinstance(x, float) and isinstance(y, float) and math.isnan(x) and math.isnan(y):
        return True
    return type(x) is type(y) and x == y


def rows_equal(a, b) -> bool:
    """True when two lists of rows hold the same runs with identical values (NaN equals NaN, order by run id)."""
    a = sorted(a, key=lambda r: r["run_id"])
    b = sorted(b, key=lambda r: r["run_id"])
    return len(a) == len(b) and all(ra.keys() == rb.keys() and all(_same(ra[k], rb[k]) for k in ra)
                                    for ra, rb in zip(a, b))


def rows_frame(rows):
    """A pandas DataFrame of the rows: private (``_``) keys dropped, sorted by run id; ValueError on a duplicate."""
    import pandas as pd

    df = pd.DataFrame([{k: v for k, v in r.items() if not k.startswith("_")} for r in rows])
    if len(df) and df["run_id"].duplicated().any():
        dup = int(df.loc[df["run_id"].duplicated(), "run_id"].iloc[0])
        raise ValueError(f"run id {dup} appears twice in the results")
    return df.sort_values("run_id", kind="stable").reset_index(drop=True) if len(df) else df


def write_table(df, out_dir: str) -> list:
    """Write ``runs.parquet`` (pyarrow) and ``runs.csv`` into ``out_dir``; returns the paths."""
    pq = os.path.join(out_dir, "runs.parquet")
    csv = os.path.join(out_dir, "runs.csv")
    df.to_parquet(pq, engine="pyarrow", index=False)
    df.to_csv(csv, index=False)
    return [pq, csv]


def wilson_interval(failures: int, n: int, z: float = Z95) -> tuple:
    """Wilson score interval (low, high) of a binomial proportion failures / n (``(0, 1)`` for n = 0)."""
    if n <= 0:
        return 0.0, 1.0
    p = failures / n
    den = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1.0 - p) / n + z * z / (4.0 * n * n)) / den
    # at 0 or n failures the bound is exactly 0 or 1 (the rounded centre - half can miss it by an ulp)
    lo = 0.0 if failures == 0 else max(0.0, centre - half)
    hi = 1.0 if failures == n else min(1.0, centre + half)
    return lo, hi


def _numeric(df, cols):
    import pandas as pd

    return [c for c in cols if pd.api.types.is_numeric_dtype(df[c]) and not pd.api.types.is_bool_dtype(df[c])]


def drivers(df, draw_cols, metrics=HEADLINE_METRICS, top: int = 5) -> dict:
    """{metric: [(draw, spearman rho), ...]} the ``top`` draws by |rho| (constant draws and NaN rho left out)."""
    out = {}
    draws = [c for c in _numeric(df, draw_cols) if df[c].nunique(dropna=True) > 1]
    for m in metrics:
        if m not in df or not draws:
            continue
        ok = df[m].notna() & np.isfinite(df[m].astype(float))
        if ok.sum() < 3:
            continue
        rk = df.loc[ok, draws + [m]].rank()
        rho = rk[draws].corrwith(rk[m])          # Pearson of the ranks = Spearman
        rho = rho[rho.notna()]
        order = rho.abs().sort_values(ascending=False).index[:top]
        out[m] = [(str(c), float(rho[c])) for c in order]
    return out


def summarize(df, spec, draw_cols, wall_s: float | None = None) -> dict:
    """summary.json of a campaign (see the module docstring)."""
    n = int(len(df))
    nf = int(df["failed"].sum()) if n else 0
    lo, hi = wilson_interval(nf, n)
    metrics = {}
    skip = set(draw_cols) | {"run_id"}
    for c in _numeric(df, [c for c in df.columns if c not in skip]):
        v = df[c].astype(float).to_numpy()
        v = v[np.isfinite(v)]
        metrics[c] = {"count": int(len(v))}
        if len(v):
            metrics[c].update({"mean": float(np.mean(v)), "min": float(np.min(v)), "max": float(np.max(v)),
                               **{f"p{q}": float(np.percentile(v, q)) for q in PERCENTILES}})
    reasons = {}
    for r in df["failure_reason"] if n else ():
        for why in filter(None, str(r).split(";")):
            reasons[why] = reasons.get(why, 0) + 1
    by = {}
    for col in ("target", "estimator"):
        if n and df[col].nunique() > 1:
            by[col] = {}
            for val, g in df.groupby(col):
                k = int(g["failed"].sum())
                by[col][str(val)] = {"runs": int(len(g)), "failed": k, "failure_rate": k / len(g),
                                     "failure_rate_ci95": list(wilson_interval(k, len(g))),
                                     "range_mean_ft_p50": float(g["range_mean_ft"].median()),
                                     "range_mean_ft_p95": float(g["range_mean_ft"].quantile(0.95))}
    out = {
        "spec": spec.to_dict(),
        "runs": n,
        "failed": nf,
        "failure_rate": nf / n if n else None,
        "failure_rate_ci95": [lo, hi],
        "failure_ci_method": "Wilson score, z = 1.96",
        "counts": {"failsafe": int(df["failsafe"].sum()) if n else 0,
                   "unresolved": int((~df["resolved"].astype(bool)).sum()) if n else 0,
                   "nonfinite": int(df["nonfinite"].sum()) if n else 0,
                   "failure_reasons": reasons},
        "metrics": metrics,
        "drivers_spearman": drivers(df, draw_cols) if n else {},
    }
    if by:
        out["by"] = by
    if wall_s is not None:
        out["wall_time_s"] = float(wall_s)
        out["runs_per_s"] = n / wall_s if wall_s > 0 else None
    return out


def write_summary(summary: dict, out_dir: str) -> str:
    """Write summary.json (strict JSON) into ``out_dir``."""
    from hil_bridge.jsonsafe import dump

    path = os.path.join(out_dir, "summary.json")
    with open(path, "w", encoding="utf-8") as fh:
        dump(summary, fh, indent=1)
    return path
