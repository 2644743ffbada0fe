"""``hopfield-auv campaign [SPEC.toml]``: a Monte Carlo campaign of thesis missions on dispersed plants.

The spec (:mod:`hil_bridge.campaign.spec`) says what is dispersed and what counts as a failure; without a
file the default dispersion is used (coefficients +-20 %, sensor noise, a current). The quick flags
override the spec's ``[campaign]`` table. Every run draws from its own random stream, so the rows do not
depend on the executor; ``--replay I`` reruns case I alone and writes its full run directory.

Files in ``--out``: ``runs.parquet`` and ``runs.csv`` (one row per run, sorted by run id),
``summary.json`` (percentiles, failure rate with a 95 % Wilson interval, drivers), ``metrics.png``,
``drivers.png``, ``tracks.png``.
"""
from __future__ import annotations

import os
import sys
import time

from hil_bridge.commands import _args as A
from hil_bridge.jsonsafe import dumps

__all__ = ["add_parser", "run", "EXECUTE"]


def execute(spec, run_ids, batch_size, progress, scheduler=None, workers=None):
    """The campaign's rows: on Dask (a local cluster on 127.0.0.1 of ``workers`` processes, or the cluster at
    ``scheduler``), or in this process when ``workers`` is 0."""
    from hil_bridge.campaign.case import run_batch

    if workers == 0 and scheduler is None:
        from hil_bridge.campaign.executor import execute_serial
        return execute_serial(spec, run_ids, batch_size, progress)
    from hil_bridge.campaign.dask_exec import execute_dask
    return execute_dask(run_batch, spec, run_ids, batch_size, scheduler=scheduler, n_workers=workers,
                        progress=progress)


#: the executor hook ``execute(spec, run_ids, batch_size, progress, scheduler, workers) -> rows``
EXECUTE = execute


def add_parser(p) -> None:
    """Arguments of ``campaign``."""
    from hil_bridge.campaign.spec import ESTIMATORS, MAX_RUNS, MISSION_KINDS
    from hil_bridge.scenarios.config import TARGET_HELP

    p.add_argument("spec", nargs="?", default=None, metavar="SPEC.toml", type=A.existing_file("a spec file"),
                   help="campaign spec (TOML: [campaign], [dispersion], [failure]); default: the dispersion of "
                        "campaigns/dispersed.toml (coefficients +-20 %%, sensor noise, current) with 100 runs, seed 0")
    p.add_argument("--runs", type=A.integer(1, MAX_RUNS), default=None, metavar="N", help="number of runs")
    p.add_argument("--seed", type=A.integer(0, 2 ** 63 - 1), default=None, metavar="S", help="campaign seed")
    p.add_argument("--mission", choices=MISSION_KINDS, default=None, help="thesis mission (default waypoints)")
    p.add_argument("--target", type=A.target, default=None, metavar="TARGET", help=TARGET_HELP)
    p.add_argument("--estimator", choices=ESTIMATORS, default=None,
                   help="hopfield (the thesis), rls (least squares) or fixed (the identified model's controller, "
                        "adaptation off)")
    p.add_argument("--rls-p0", type=A.number(0.0, 1e12, lo_open=True), default=None, metavar="P0",
                   help="initial covariance P0 = P0 I of --estimator rls (default 1e4, the channel image's)")
    p.add_argument("--duration", type=A.MISSION_S, default=None, metavar="S", help="mission length (s, default 300)")
    p.add_argument("--ts", type=A.STEP_S, default=None, metavar="S", help="firmware and plant step (s, default 0.1)")
    p.add_argument("--batch-size", type=A.integer(1, 10_000), default=None, metavar="B",
                   help="runs per executor task, flown at once on the batched plant (default: two tasks per "
                        "worker, at most 250 runs)")
    p.add_argument("--workers", type=A.integer(0, 256), default=None, metavar="N",
                   help="worker processes of the local Dask cluster (127.0.0.1; default one per core); 0: run in "
                        "this process without Dask; with --scheduler: wait for N workers there")
    p.add_argument("--scheduler", metavar="tcp://HOST:PORT", type=A.text("a scheduler address"), default=None,
                   help="an existing Dask scheduler to run on instead of a local cluster")
    p.add_argument("--replay", type=A.integer(0, MAX_RUNS - 1), default=None, metavar="I",
                   help="rerun case I alone and write its run directory (ticks.csv, figures, summary.json) in --out")
    p.add_argument("--out", metavar="DIR", type=A.out_dir, default=None,
                   help="output directory (created and checked first; default a new temporary directory)")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON line last")


def load(args):
    """The checked spec of the command line: the file (or the default) with the flags on top."""
    from hil_bridge.campaign.spec import default_spec, load_spec

    spec = load_spec(args.spec) if args.spec else default_spec()
    kw = {k: v for k, v in (("runs", args.runs), ("seed", args.seed), ("mission", args.mission),
                            ("estimator", args.estimator), ("duration_s", args.duration), ("ts_s", args.ts),
                            ("batch_size", args.batch_size), ("rls_p0", args.rls_p0)) if v is not None}
    if args.target is not None:
        kw["target"] = args.target.name
    return spec.replace(**kw) if kw else spec


class _Bar:
    """Progress bar on stderr (a failing stderr turns it off, never the campaign)."""

    def __init__(self, enabled: bool):
        self.on = enabled
        self.t0 = time.perf_counter()

    def __call__(self, done: int, total: int) -> None:
        if not self.on:
            return
        el = time.perf_counter() - self.t0
        width = 30
        k = width * done // max(1, total)
        eta = el / done * (total - done) if done else float("nan")
        try:
            sys.stderr.write(f"\r  [{'#' * k}{'.' * (width - k)}] {done}/{total} runs, {el:.0f} s, eta {eta:.0f} s")
            if done >= total:
                sys.stderr.write("\n")
            sys.stderr.flush()
        except (OSError, ValueError):
            self.on = False


def run(args) -> int:
    """Run the campaign (or replay one case); write the table, summary and figures."""
    import tempfile

    from hil_bridge.campaign.case import nominal_run, replay
    from hil_bridge.campaign.results import HEADLINE_METRICS, rows_frame, summarize, write_summary, write_table

    for mod in ("pandas", "pyarrow"):
        try:
            __import__(mod)
        except ImportError:
            raise ValueError(f"campaign needs {mod}: pip install 'hopfield-auv[campaign]'") from None
    spec = load(args)                # every bad input ends here, before any run
    if args.replay is not None:
        if args.replay >= spec.runs:
            raise ValueError(f"--replay: run id {args.replay} is not in the campaign (runs 0..{spec.runs - 1})")
        if args.out is None:
            raise ValueError("--replay needs --out DIR for the run directory")
        row, files = replay(spec, args.replay, args.out)
        out = {k: v for k, v in row.items() if not k.startswith("_")}
        out["files"] = files
        if args.json:
            print(dumps(out))
        else:
            print(f"campaign case {args.replay} (seed {spec.seed}): failed {row['failed']}"
                  f"{' (' + row['failure_reason'] + ')' if row['failed'] else ''}; range mean "
                  f"{row['range_mean_ft']:.2f} ft")
            for f in files:
                print(f"  wrote        {f}")
        return 0
    from hil_bridge.campaign.dask_exec import CampaignRunError, check_scheduler, default_workers
    from hil_bridge.campaign.spec import auto_batch_size

    if args.scheduler is not None:
        check_scheduler(args.scheduler, args.workers)       # unreachable: one line naming it, exit 2, no run
        workers = args.workers
    else:
        workers = default_workers() if args.workers is None else args.workers
    batch = spec.batch_size or auto_batch_size(spec.runs, workers or 1)
    out_dir = args.out or tempfile.mkdtemp(prefix="hopfield-auv-campaign-")
    if not args.json:
        print(f"campaign: {spec.runs} runs of the {spec.mission} mission ({spec.duration_s:g} s), target "
              f"{spec.target}, estimator {spec.estimator}, seed {spec.seed}; {len(spec.dispersion)} dispersed "
              f"parameters", file=sys.stderr)
    t0 = time.perf_counter()
    try:
        rows = EXECUTE(spec, range(spec.runs), batch, _Bar(True), scheduler=args.scheduler, workers=workers)
    except CampaignRunError as exc:
        print(f"hopfield-auv: campaign failed: {exc}", file=sys.stderr)
        return 1
    wall = time.perf_counter() - t0
    df = rows_frame(rows)
    if len(df) != spec.runs:
        raise RuntimeError(f"the executor returned {len(df)} rows for {spec.runs} runs")
    from hil_bridge.campaign.case import DERIVED_COLUMNS
    draws = list(spec.dist_names()) + list(DERIVED_COLUMNS)
    summary = summarize(df, spec, draws, wall_s=wall)
    files = write_table(df, out_dir)
    from hil_bridge.plots.campaign_plots import plot_campaign
    files += plot_campaign(df, rows, summary["drivers_spearman"], out_dir, HEADLINE_METRICS, nominal_run(spec))
    summary["files"] = files + [os.path.join(out_dir, "summary.json")]
    write_summary(summary, out_dir)
    if args.json:
        print(dumps(summary))
        return 0
    lo, hi = summary["failure_rate_ci95"]
    print(f"campaign: {summary['runs']} runs in {wall:.1f} s ({summary['runs_per_s']:.2f} runs/s)")
    print(f"  failed       {summary['failed']} ({100 * summary['failure_rate']:.1f} %, 95 % CI "
          f"{100 * lo:.1f}..{100 * hi:.1f} %): {summary['counts']['failure_reasons'] or 'none'}")
    for m in ("range_mean_ft", "range_max_after_resolve_ft", "cross_track_max_ft", "depth_err_mean_ft"):
        s = summary["metrics"].get(m, {})
        if s.get("count"):
            print(f"  {m:28s} p50 {s['p50']:.2f}  p95 {s['p95']:.2f}  max {s['max']:.2f}")
    for f in summary["files"]:
        print(f"  wrote        {f}")
    return 0
