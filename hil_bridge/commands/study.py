"""``hopfield-auv study network|first-order|linear|pendulum``: the thesis's single-channel studies."""
from __future__ import annotations

import sys

from firmware_py.design.image import ESTIMATORS, INTEGRATORS, NEURONS

from hil_bridge.commands import _args as A
from hil_bridge.jsonsafe import dumps

__all__ = ["add_parser", "run"]

#: run length (s); the samples are bounded by A.MAX_TICKS too
_DURATION = A.number(0.0, 1e5, lo_open=True, unit="s")


def add_parser(p) -> None:
    """Arguments of ``study``."""
    p.add_argument("name", choices=("network", "first-order", "linear", "pendulum"), help="which study")
    p.add_argument("--estimator", choices=ESTIMATORS, default="hopfield", help="Hopfield network or RLS baseline")
    p.add_argument("--neuron", choices=NEURONS, help="neuron transfer characteristic")
    p.add_argument("--integrator", choices=INTEGRATORS, help="Hopfield integration over one sample")
    sub = A.param_integer("ADP_SUBSTEPS")
    p.add_argument("--substeps", type=sub, help=f"sub-steps per sample for euler/rk4/implicit ({sub.range_text})")
    p.add_argument("--maxval", type=A.number(0.0, 1e6, lo_open=True), help="neuron bound (saturation, sigmoid, tanh)")
    lam = A.param_number("CRS_LAMBDA", "DEP_LAMBDA", "SPD_LAMBDA")
    p.add_argument("--lam", type=lam, help=f"Hopfield gain lambda ({lam.range_text})")
    alpha = A.param_number("CRS_ALPHA", "DEP_ALPHA", "SPD_ALPHA")
    p.add_argument("--alpha", type=alpha, help=f"weight-filter pole alpha ({alpha.range_text})")
    p.add_argument("--ts", type=A.STEP_S, help=f"sample time ({A.STEP_S.range_text})")
    p.add_argument("--duration", type=_DURATION, help=f"run length ({_DURATION.range_text})")
    p.add_argument("--no-gp-bound", action="store_true", help="do not bound g_p (linear, pendulum)")
    beta = A.param_number("CRS_BETA", "DEP_BETA", "SPD_BETA")
    p.add_argument("--gp-beta", type=beta, help=f"g_p bound: |g_p| >= beta |g_p_hat| ({beta.range_text})")
    p.add_argument("--rls-p0", type=A.number(0.0, 1e15, lo_open=True),
                   help="RLS initial covariance P0 (times identity)")
    p.add_argument("--noise", type=A.number(0.0, 1e6), default=0.0,
                   help="measurement noise standard deviation (output units)")
    p.add_argument("--seed", type=A.integer(0, 2**32 - 1), default=0, help="noise seed (0..2^32-1)")
    p.add_argument("--json", action="store_true", help="print one JSON summary as the last line")
    p.add_argument("--plot", metavar="FILE.png", type=A.out_file(".png"), help="write the study's figure")


def run(args) -> int:
    """Run the study; print a short report or JSON."""
    from hil_bridge.scenarios import studies

    d = studies.DEFAULTS[args.name]
    A.check_ticks(args.duration or d["duration"], args.ts or d["ts"])
    kw = dict(estimator=args.estimator, neuron=args.neuron, integrator=args.integrator, substeps=args.substeps,
              maxval=args.maxval, lam=args.lam, alpha=args.alpha, ts=args.ts, duration=args.duration,
              gp_beta=args.gp_beta, rls_p0=args.rls_p0, noise=args.noise, seed=args.seed,
              no_gp_bound=args.no_gp_bound)
    kw = {k: v for k, v in kw.items() if v is not None and v is not False}
    if args.name in ("network", "first-order"):
        for bad in ("no_gp_bound", "gp_beta", "noise"):
            if kw.get(bad):
                raise ValueError(f"--{bad.replace('_', '-')} does not apply to the {args.name} study")
        kw.pop("noise", None); kw.pop("seed", None)
    if args.name == "first-order":
        for bad in ("neuron", "integrator", "substeps", "maxval"):
            if bad in kw:
                raise ValueError(f"--{bad} does not apply to the first-order study (continuous linear neurons)")
    if kw.get("integrator") in ("exact", "implicit") and kw.get("neuron") in ("sigmoid", "tanh"):
        raise ValueError(f"--integrator {kw['integrator']} needs a linear or saturation neuron (use rkf45)")
    if kw.get("neuron") in ("sigmoid", "tanh") and "maxval" not in kw:
        raise ValueError(f"a {kw['neuron']} neuron needs --maxval")
    if kw.get("neuron") in ("sigmoid", "tanh") and "integrator" not in kw:
        kw["integrator"] = "rkf45"

    def progress(k, n):
        if not args.json and n > 20000:
            sys.stderr.write(f"\r  tick {k}/{n}")
    fn = studies.STUDIES[args.name]
    if args.name in ("linear", "pendulum"):
        kw["progress"] = progress
    result = fn(**kw)
    if args.plot:
        from hil_bridge.plots.study_plots import plot_study
        plot_study(result, args.plot)
    s = result.summary
    if args.json:
        print(dumps(s))
    else:
        print(f"study {s['study']} ({s['params'].get('estimator', 'hopfield')})")
        print(f"  theta_final  {[round(v, 6) for v in s['theta_final']]}")
        print(f"  theta_true   {[round(v, 6) for v in s['theta_true']]}")
        print(f"  rel. error   {s['theta_rel_err_final']:.3g}")
        print(f"  converged    {s['converge_time_s']} s (last time the error exceeded 5 %)")
        print(f"  max |y|      {s['max_abs_output']:.6g}")
        if s["tracking_err_max_last"] is not None:
            print(f"  max |y - y_m| over the last 20 %  {s['tracking_err_max_last']:.4g}")
        if args.plot:
            print(f"  figure       {args.plot}")
    return 0
