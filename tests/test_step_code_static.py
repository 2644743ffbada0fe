"""Static (AST) check of every step function: no array constructors, no `@`/np.dot/np.matmul/np.outer/np.einsum
producing new arrays, no list/dict/set displays or comprehensions, no I/O, no clock calls.

Step code is found by a registry (below) plus a naming convention: every ``def step`` under firmware_py/ must be
registered. A ``@``/``np.dot`` whose result is passed straight to ``float()`` (or ``_F32()``, the float32 scalar of the
single-precision channel) is a scalar dot product and allowed.
"""
import ast
import pathlib

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]

#: file -> functions that run per tick (helpers they call included; Class.method for methods)
STEP_CODE = {
    "firmware_py/dac/channel.py": ["step", "_filter", "_weight_filter_dw", "_control", "saturate_output", "reject_input",
                                   "freeze_refuses", "end_tick", "_control_single", "_step_single"],
    "firmware_py/dac/first_order.py": ["step", "derivatives", "control"],
    "firmware_py/estimators/hopfield.py": ["update", "_rhs", "_g_into", "_implicit", "_implicit_single", "_rkf45", "apply_gp_bound"],
    "firmware_py/estimators/rls.py": ["update", "apply_gp_bound"],
    "firmware_py/targets/fixed.py": ["step", "_control", "_hopfield", "_quantize", "_implicit", "_r64", "_c64",
                                     "_div", "_sat", "_filter_y", "step_q", "set_u_q", "_rescale_in", "_core",
                                     "_end"],
    "firmware_py/targets/record.py": ["step"],
    "firmware_py/targets/analog.py": ["step", "rail", "multiply", "network_derivatives", "first_order_derivatives",
                                      "first_order_nodes", "_filters", "_advance", "_weight_filter", "_network", "_control",
                                      "_clamp", "_r"],
    "fixedpoint/kernels.py": ["Terms.__call__", "MatVec.__call__", "RoundSaturate.__call__"],
    "firmware_py/targets/c_channel.py": ["step_f32", "step_fx32", "step_q_fx32", "set_u_q_fx32", "_quantize",
                                         "_in_word"],
    "firmware_py/targets/c_vehicle.py": ["step_vehicle", "step_vehicle_fx"],
    "firmware_py/vehicle/control.py": ["step", "_check_sensors", "_check_sensors_f32", "_track", "_safe_outputs",
                                       "_telemetry", "_step_fx", "_float_views"],
    "firmware_py/vehicle/control_fx.py": ["step_q", "time_q", "_dt_q", "_zdot_q", "_age", "_check_sensors_q",
                                          "safe_outputs_q", "_track_q", "_telemetry_q"],
    "firmware_py/vehicle/firmware.py": ["step"],
    "firmware_py/guidance/path_follower.py": ["wrap_pi", "error_posture", "commands", "wrap_pi_f32", "hypot_f32",
                                              "error_posture_f32", "commands_f32"],
    "firmware_py/guidance/reference.py": ["reference_at", "_arc", "reference_at_f32"],
    "firmware_py/fw_math.py": ["f32", "sincos_f32", "sin_f32", "cos_f32"],
}
#: files whose ``step`` is not per-tick step code of the vehicle (none today)
NOT_STEP = set()

CONSTRUCTORS = {"zeros", "ones", "empty", "full", "array", "asarray", "ascontiguousarray", "zeros_like", "ones_like",
                "empty_like", "full_like", "arange", "linspace", "eye", "identity", "concatenate", "stack", "vstack",
                "hstack", "column_stack", "copy", "tile", "repeat", "meshgrid", "fromiter"}
NEED_OUT = {"dot", "matmul", "outer", "einsum", "inner", "kron", "tensordot"}
IO = {"print", "open", "input"}
CLOCK_MODULES = {"time", "datetime"}


def _functions(tree):
    out = {}
    for node in tree.body:
        if isinstance(node, ast.FunctionDef):
            out[node.name] = node
        elif isinstance(node, ast.ClassDef):
            for sub in node.body:
                if isinstance(sub, ast.FunctionDef):
                    out[f"{node.name}.{sub.name}"] = sub
    return out


def violations(fn):
    """List of (line, message) for one function node."""
    bad = []
    scalar_ok = set()
    for node in ast.walk(fn):
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id in ("float", "_F32") \
                and node.args:
            scalar_ok.add(id(node.args[0]))
    for node in ast.walk(fn):
        if isinstance(node, (ast.List, ast.Dict, ast.Set, ast.ListComp, ast.DictComp, ast.SetComp, ast.GeneratorExp)):
            bad.append((node.lineno, f"{type(node).__name__} display/comprehension"))
        elif isinstance(node, ast.BinOp) and isinstance(node.op, ast.MatMult) and id(node) not in scalar_ok:
            bad.append((node.lineno, "@ creates an array"))
        elif isinstance(node, ast.AugAssign) and isinstance(node.op, ast.MatMult):
            bad.append((node.lineno, "@= creates an array"))
        elif isinstance(node, ast.Call):
            f = node.func
            if isinstance(f, ast.Name) and f.id in IO:
                bad.append((node.lineno, f"I/O call {f.id}()"))
            if isinstance(f, ast.Attribute):
                base = f.value
                if isinstance(base, ast.Name) and base.id in ("np", "numpy"):
                    if f.attr in CONSTRUCTORS:
                        bad.append((node.lineno, f"array constructor np.{f.attr}"))
                    if f.attr in NEED_OUT and not any(k.arg == "out" for k in node.keywords) and id(node) not in scalar_ok:
                        bad.append((node.lineno, f"np.{f.attr} without out="))
                if isinstance(base, ast.Name) and base.id in CLOCK_MODULES:
                    bad.append((node.lineno, f"clock call {base.id}.{f.attr}"))
                if isinstance(base, ast.Attribute) and isinstance(base.value, ast.Name) and base.value.id in CLOCK_MODULES:
                    bad.append((node.lineno, f"clock call {base.value.id}.{base.attr}.{f.attr}"))
                if f.attr in ("copy", "tolist", "astype") and not node.args:
                    bad.append((node.lineno, f".{f.attr}() allocates"))
    return bad


@pytest.mark.parametrize("path", sorted(STEP_CODE))
def test_step_functions_are_clean(path):
    tree = ast.parse((ROOT / path).read_text())
    fns = _functions(tree)
    problems = []
    for name in STEP_CODE[path]:
        assert name in fns, f"{path}: registered step function {name} not found"
        problems += [f"{path}:{ln} {name}: {msg}" for ln, msg in violations(fns[name])]
    assert not problems, "\n".join(problems)


def test_every_step_is_registered():
    found = []
    for p in sorted((ROOT / "firmware_py").rglob("*.py")):
        rel = p.relative_to(ROOT).as_posix()
        tree = ast.parse(p.read_text())
        if "step" in _functions(tree) and rel not in NOT_STEP:
            found.append(rel)
    missing = [f for f in found if f not in STEP_CODE]
    assert not missing, f"step functions not in the static-check registry: {missing}"


def test_checker_catches_each_rule():
    src = '''
def step(s, a, b):
    x = np.zeros(3)
    y = a @ b
    z = [1, 2]
    w = {k: 1 for k in a}
    print(a)
    t = time.perf_counter()
    np.outer(a, b)
    q = float(a @ b)
    np.matmul(a, b, out=s)
'''
    fn = _functions(ast.parse(src))["step"]
    msgs = [m for _, m in violations(fn)]
    assert len(msgs) == 7, msgs
