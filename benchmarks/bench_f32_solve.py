"""Does single precision lose the weak directions of T? The f32 channel's implicit solve measured on the mission.

Flies the 300 s waypoint mission on the ``f32`` target (single precision only: the Cholesky factorization of
A = I - h lam T and the triangular solves in float32, :func:`firmware_py.estimators.hopfield._implicit_single`)
and, at every solve, repeats it in float64 on the same float32 data. Per channel it reports:

- ``cond_T``: the largest ratio of -T's extreme eigenvalues seen (the closed-loop regressor's conditioning);
- ``cond_A``: the largest condition number of A = I - h lam T, the matrix the solve works on (the weak
  directions of T are damped by the identity: cond_A is what the float32 factorization sees);
- ``solve_rel_err``: max over ticks of ||theta_f32solve - theta_f64solve|| / ||theta_f64solve||, the error
  that the float32 arithmetic of the solve adds (the same float32 T, C and U in both);
- ``weak_rel_err``: the same error projected on the eigenvector of -T's smallest eigenvalue, relative to
  theta's component there (max over ticks where that component is at least 1e-3 ||theta||);
- ``storage_rel_err``: the error the float32 storage of T alone already gives (the float64 solve with T's
  high word only against the float64 solve with T's double-word hi + lo), the rounding the f32 target accepted
  before this change, for scale.

Prints one JSON object (``python benchmarks/bench_f32_solve.py [--duration S]``).
"""
import argparse
import json

import numpy as np

from firmware_py.dac import channel as dac_channel
from firmware_py.estimators import hopfield
from hil_bridge.scenarios.accuracy import mission_accuracy


def _solve64(t_mat, c_vec, u0, h, lam, substeps):
    hl = float(h) * float(lam)
    a = np.eye(len(u0)) - hl * np.asarray(t_mat, np.float64)
    u = np.asarray(u0, np.float64).copy()
    b = hl * np.asarray(c_vec, np.float64)
    for _ in range(substeps):
        u = np.linalg.solve(a, u + b)
    return u, a


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=300.0, help="mission length, s (default 300)")
    args = ap.parse_args(argv)
    stats = {}
    current = {}
    orig_step, orig_solve = dac_channel._step_single, hopfield._implicit_single

    def step(state, y, v, adapt):
        current["ch"] = state
        return orig_step(state, y, v, adapt)

    def solve(est, t_mat, c_vec):
        ch = current["ch"]
        u0 = est.u.astype(np.float64)
        t32, c32 = np.array(t_mat, np.float64), np.array(c_vec, np.float64)
        orig_solve(est, t_mat, c_vec)
        ref, a = _solve64(t32, c32, u0, est.h, est.lam, est.substeps)
        s = stats.setdefault(id(ch), {"cond_T": 0.0, "cond_A": 0.0, "solve_rel_err": 0.0, "weak_rel_err": 0.0,
                                      "storage_rel_err": 0.0, "solves": 0, "state": ch})
        s["solves"] += 1
        nrm = float(np.linalg.norm(ref)) or 1.0
        s["solve_rel_err"] = max(s["solve_rel_err"], float(np.linalg.norm(est.u - ref)) / nrm)
        mu, vec = np.linalg.eigh(-t32)
        if mu[0] > 0:
            s["cond_T"] = max(s["cond_T"], float(mu[-1] / mu[0]))
        s["cond_A"] = max(s["cond_A"], float(np.linalg.cond(a)))
        w = vec[:, 0]
        comp = abs(float(w @ ref))
        if comp >= 1e-3 * nrm:
            s["weak_rel_err"] = max(s["weak_rel_err"], abs(float(w @ (est.u - ref))) / comp)
        if ch.tc_hold == 1 and ch.compensated_tc:
            npar = ch.npar
            t_dw = t32 + ch.tc_lo[:npar * npar].reshape(npar, npar)
            c_dw = c32 + ch.tc_lo[npar * npar:]
            ref_dw, _ = _solve64(t_dw, c_dw, u0, est.h, est.lam, est.substeps)
            s["storage_rel_err"] = max(s["storage_rel_err"], float(np.linalg.norm(ref - ref_dw)) / nrm)

    dac_channel._step_single, hopfield._implicit_single = step, solve
    try:
        r = mission_accuracy("waypoints", targets=("f32",), duration=args.duration)
    finally:
        dac_channel._step_single, hopfield._implicit_single = orig_step, orig_solve
    # name each channel state by its final theta (the report's theta_final per channel)
    names = {tuple(v): k for k, v in r["f32"]["theta_final"].items()}
    chans = {}
    for s in stats.values():
        name = names.get(tuple(float(t) for t in s.pop("state").theta), "other")
        chans[name] = s
    out = {"duration_s": args.duration, "position_div_ft": r["f32"]["position_div_ft"], "channels": chans}
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
