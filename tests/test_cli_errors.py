"""CLI error contract (issue #12, item 5): every user error is one line ``hopfield-auv: error: ...``, exit 2.

The walk introspects the argparse actions of every command (``hil_bridge.cli._build_parser()``) and feeds
each numeric flag nan, inf, -inf, 1e308, '', -1 (and 0 where 0 means nothing) and each text flag ''. It
calls :func:`hil_bridge.cli.main` in-process with every command's ``run`` replaced by a stub that fails the
test, so a value that passes the parser is reported instead of starting a mission. The other tests are real
cases an adversarial tester found (bound port, unwritable --out, wrong-shape models, WPL out of range, NaN
in --json), some through the ``hopfield-auv`` console script.
"""
import argparse
import json
import math
import os
import socket
import subprocess
import sys

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hil_bridge import cli

from test_mavlink_helpers import free_udp_port

#: a valid command line to which one bad flag is appended (positional and required arguments given)
BASE = {"study": ["study", "linear"], "sysid": ["sysid"], "trim": ["trim", "--speed", "2"],
        "mission": ["mission", "waypoints"], "accuracy": ["accuracy"], "plant": ["plant"],
        "firmware": ["firmware"], "gcs": ["gcs"], "image": ["image", "linear"]}

#: numeric flags of each command as the README and --help describe them (the walk must cover at least these,
#: whatever the introspection finds)
NUMERIC = {
    "study": ("--substeps", "--maxval", "--lam", "--alpha", "--ts", "--duration", "--gp-beta", "--rls-p0",
              "--noise", "--seed"),
    "sysid": ("--speed", "--ts"),
    "trim": ("--speed", "--zg"),
    "mission": ("--kx", "--ky", "--kpsi", "--kz", "--look-ahead", "--duration", "--ts", "--time-scale"),
    "accuracy": ("--duration", "--margin"),
    "plant": ("--hil-port", "--time-scale", "--ts", "--duration", "--start-timeout", "--actuator-timeout"),
    "firmware": ("--hil-port", "--time-scale", "--ts", "--duration", "--start-timeout", "--tick-timeout",
                 "--sensor-wait", "--lost-ticks"),
    "gcs": ("--duration", "--timeout"),
    "image": ("--ts",),
}
#: flags for which 0 is a meaningful value (gain 0 switches a path-follower term off; no noise; seed 0)
ZERO_OK = {"--kx", "--ky", "--kpsi", "--kz", "--look-ahead", "--noise", "--seed"}
BAD_NUMBERS = ("nan", "inf", "-inf", "1e308", "", "-1")


def _subparsers():
    parser = cli._build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return sub.choices


def _is_numeric(action) -> bool:
    return action.type in (int, float) or getattr(action.type, "number_kind", None) in ("int", "float")


def _value_actions(sp):
    """Options that take one value (store/append), by their first option string."""
    out = {}
    for a in sp._actions:
        takes_one = isinstance(a, (argparse._StoreAction, argparse._AppendAction)) and a.nargs in (None, "?")
        if a.option_strings and takes_one:
            out[a.option_strings[0]] = a
    return out


@pytest.fixture
def no_run(monkeypatch):
    """main() with every command's run replaced: parsing a bad value must already fail."""
    real = cli._build_parser

    def must_not_run(args):
        raise AssertionError(f"the parser accepted the command line and would run {args.command}")

    def build():
        parser = real()
        for sp in next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction)).choices.values():
            sp.set_defaults(_run=must_not_run)
        return parser
    monkeypatch.setattr(cli, "_build_parser", build)
    for key in ("CAN_INTERFACE", "CAN_CHANNEL", "CAN_CONFIG"):
        monkeypatch.delenv(key, raising=False)


def _call(argv, capsys):
    """(exit status, stderr) of main(argv); SystemExit counts as its code (the contract allows either)."""
    try:
        rc = cli.main(argv)
    except SystemExit as exc:
        rc = exc.code
    cap = capsys.readouterr()
    return rc, cap.err


def _one_line_error(rc, err, flag=None):
    """None if ``err`` is the contract's one line (naming ``flag``) with exit 2, else what is wrong."""
    lines = [ln for ln in err.splitlines() if ln.strip()]
    if rc != 2:
        return f"exit {rc!r}, stderr {err[-300:]!r}"
    if "Traceback" in err or len(lines) != 1:
        return f"not one line: {err[-300:]!r}"
    if not lines[0].startswith("hopfield-auv: error: "):
        return f"wrong prefix: {lines[0]!r}"
    if flag is not None and flag not in lines[0]:
        return f"does not name {flag}: {lines[0]!r}"
    return None


@pytest.mark.parametrize("command", sorted(BASE))
def test_every_numeric_flag_rejects_non_finite_huge_empty_negative_and_meaningless_zero(command, no_run, capsys):
    sp = _subparsers()[command]
    acts = _value_actions(sp)
    found = {f for f, a in acts.items() if _is_numeric(a)}
    missing = set(NUMERIC[command]) - set(acts)
    assert not missing, f"{command}: flags gone: {missing}"
    flags = sorted(found | set(NUMERIC[command]))
    failures = []
    for flag in flags:
        values = BAD_NUMBERS + (() if flag in ZERO_OK else ("0",))
        for v in values:
            why = _one_line_error(*_call(BASE[command] + [flag, v], capsys), flag=flag)
            if why:
                failures.append(f"{command} {flag} {v!r}: {why}")
    assert not failures, "\n".join(failures)


@pytest.mark.parametrize("command", sorted(BASE))
def test_every_text_flag_rejects_the_empty_string(command, no_run, capsys):
    sp = _subparsers()[command]
    texts = [f for f, a in _value_actions(sp).items() if not _is_numeric(a) and not a.choices]
    assert texts or command in ("trim",), command
    failures = []
    for flag in texts:
        why = _one_line_error(*_call(BASE[command] + [flag, ""], capsys), flag=flag)
        if why:
            failures.append(f"{command} {flag} '': {why}")
    assert not failures, "\n".join(failures)


@pytest.mark.parametrize("argv, flag", [
    (["mission", "waypoints", "--link", "bogus"], "--link"),          # argparse's own choices error
    (["study", "bogus"], "name"),
    (["trim"], "--speed"),                                             # a required flag
    (["gcs", "--mode", "FLY"], "--mode"),
    (["image", "linear", "--ts"], "--ts"),                             # a flag without its value
])
def test_argparse_errors_name_the_program_not_the_subcommand(argv, flag, no_run, capsys):
    rc, err = _call(argv, capsys)
    assert _one_line_error(rc, err, flag) is None, err
    assert "hopfield-auv mission:" not in err and "usage:" not in err


def test_out_of_range_messages_say_why(no_run, capsys):
    rc, err = _call(["mission", "waypoints", "--ky", "7"], capsys)
    assert rc == 2 and "--ky: " in err and "[0, 2]" in err and "PF_KY" in err, err   # the parameter table's range
    rc, err = _call(["study", "linear", "--lam", "1e13"], capsys)
    assert rc == 2 and "LAMBDA" in err, err


@pytest.mark.parametrize("argv", [["mission", "waypoints", "--mavlink", "none", "--ts", "0.0001"],   # 3e6 ticks
                                  ["study", "first-order", "--ts", "0.0001", "--duration", "1e5"]])
def test_too_many_ticks_are_refused_before_the_run(argv, capsys):
    """Two flags together: checked first thing in run (the real run, which must not start)."""
    rc, err = _call(argv, capsys)
    assert _one_line_error(rc, err, "--duration / --ts") is None and "ticks" in err, err


def test_valid_readme_and_test_values_still_parse(tmp_path, monkeypatch):
    """The README's command lines and the values the tests and the orchestrator use pass the converters."""
    monkeypatch.chdir(tmp_path)
    key = tmp_path / "vehicle.key"
    key.write_bytes(bytes(range(32)))
    models = tmp_path / "models.json"
    models.write_text(json.dumps({"course": [[-0.1672], [1.0, 0.499]], "depth": [[0.1832], [1.0, 0.08809]],
                                  "surge": [[0.0007173], [1.0, 0.1566]]}))
    wpl = tmp_path / "up.waypoints"
    wpl.write_text("QGC WPL 110\n0\t1\t6\t16\t0\t0\t0\t0\t36.6000548\t-121.8999318\t-6.096\t1\n"
                   "1\t0\t6\t16\t75\tnan\t0\t0\t36.6004381\t-121.8999318\t-7.62\t1\n")
    lines = [
        ["mission", "waypoints", "--link", "can", "--out", "runs/waypoints"],
        ["study", "linear", "--lam", "1e6", "--ts", "0.1", "--duration", "100", "--noise", "0.01", "--seed", "3"],
        ["study", "pendulum", "--lam", "16e10", "--rls-p0", "1e12", "--gp-beta", "0.5"],
        ["study", "first-order", "--alpha", "100", "--plot", "fo.png"],
        ["trim", "--speed", "2", "--json"], ["sysid", "--channel", "depth", "--speed", "2", "--ts", "0.1"],
        ["mission", "schedule", "--link", "mavlink", "--sync", "realtime", "--time-scale", "10", "--kx", "0",
         "--look-ahead", "6", "--target", "fx16", "--mavlink", "none", "--duration", "20"],
        ["mission", "waypoints", "--target", "c-fx32", "--home", "36.6,-121.9,0", "--signing-key", str(key),
         "--param-file", "params.json", "--sweep-look-ahead", "0:12:2"],
        ["accuracy", "--mission", "waypoints", "--targets", "f32,fx32,fx16", "--word-lengths", "12:32", "--json"],
        ["accuracy", "--study", "first-order", "--targets", "analog", "--duration", "40", "--margin", "2"],
        ["gcs", "--connect", "udpin:127.0.0.1:14550", "--monitor", "--plot", "--set", "DEP_LAMBDA=250",
         "--upload", str(wpl), "--download", "down.waypoints", "--log", "run.tlog", "--timeout", "0.5"],
        ["gcs", "--upload", "waypoints", "--connect", "tcp:localhost:5760"],
        ["image", "waypoints", "--json", "img.json", "--header", "img.h", "--ts", "0.1"],
        ["plant", "--link", "mavlink", "--hil-port", "4560", "--inject", "corrupt:10:3", "--inject", "die:50",
         "--actuator-timeout", "2", "--out", "node"],
        ["firmware", "--models", str(models), "--param", "PF_KX=0.5", "--param", "WD_STALE_TICKS=3.0",
         "--lost-ticks", "4", "--tick-timeout", "0.5", "--sensor-wait", "0.25", "--mavlink", "udpout:127.0.0.1:14550"],
    ]
    parser = cli._build_parser()
    for argv in lines:
        parser.parse_args(argv)         # SystemExit on a refusal fails the test
    assert (tmp_path / "runs" / "waypoints").is_dir()        # --out is created while parsing
    assert not (tmp_path / "fo.png").exists()                # an output file is only probed
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".hopfield-auv-probe")] == []


def test_the_orchestrators_node_command_lines_parse(tmp_path):
    """What run_mission_nodes passes to the two node processes passes their converters."""
    from firmware_py.design.vehicle_image import THESIS_MODELS
    from hil_bridge.nodes.common import NodeConfig, write_json
    from hil_bridge.nodes.orchestrator import node_command

    models = tmp_path / "models.json"       # as run_mission_nodes writes it
    write_json(str(models), {ch: [list(map(float, nd[0])), list(map(float, nd[1]))]
                             for ch, nd in THESIS_MODELS.items()})
    cfg = NodeConfig(out_dir=str(tmp_path), params={"PF_KX": 0.5, "PF_R0": 6.0}, inject=["corrupt:5:2"],
                     actuator_timeout_s=2.0, tick_timeout_s=0.5, sensor_wait_s=0.25, mavlink="none", time_scale=4.0)
    parser = cli._build_parser()
    for node in ("plant", "firmware"):
        cmd = node_command(node, cfg, models_path=str(models))
        i = cmd.index(node)
        args = parser.parse_args(cmd[i:])
        assert args.out == str(tmp_path) and args.ts == cfg.ts and args.time_scale == 4.0


# ---------------------------------------------------------------- the tester's cases

def test_gcs_connect_on_a_bound_port_is_one_line(capsys):
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    try:
        port = s.getsockname()[1]
        rc, err = _call(["gcs", "--connect", f"udpin:127.0.0.1:{port}", "--params", "--timeout", "0.5"], capsys)
    finally:
        s.close()
    assert _one_line_error(rc, err, "--connect") is None, err
    assert "in use" in err


@pytest.mark.parametrize("url, word", [("udpin:127.0.0.1:70000", "65535"), ("udpin:127.0.0.1:0", "65535"),
                                       ("udpin:0.0.0.0:14550", "loopback"), ("serial0", "URL"),
                                       ("udpin:127.0.0.1:", "65535")])
def test_gcs_connect_bad_urls_are_refused_before_connecting(url, word, capsys):
    rc, err = _call(["gcs", "--connect", url, "--params", "--timeout", "0.5"], capsys)
    assert _one_line_error(rc, err, "--connect") is None and word in err, err


def test_unwritable_out_is_refused_before_the_mission(tmp_path, capsys):
    """--out below a regular file cannot be created: refused while parsing, not after the whole mission."""
    blocker = tmp_path / "file"
    blocker.write_text("x")
    bad = blocker / "run"
    for argv in (["mission", "waypoints", "--mavlink", "none", "--duration", "2", "--out", str(bad)],
                 ["mission", "waypoints", "--mavlink", "none", "--duration", "2", "--plot", str(bad / "m.png")],
                 ["image", "linear", "--json", str(bad / "img.json")],
                 ["plant", "--out", str(bad)]):
        rc, err = _call(argv, capsys)
        flag = next(f for f in ("--out", "--plot", "--json") if f in argv)
        assert _one_line_error(rc, err, flag) is None, (argv, err)
        assert not bad.exists()


@pytest.mark.parametrize("argv", [
    ["mission", "waypoints", "--mavlink", "none", "--duration", "1e308"],
    ["mission", "waypoints", "--mavlink", "none", "--duration", "1e300", "--ts", "1"],
    ["accuracy", "--study", "network", "--targets", "f32", "--duration", "inf"],
    ["study", "linear", "--duration", "1e308"],
    ["plant", "--duration", "1e308"],
])
def test_huge_durations_are_refused(argv, capsys):
    rc, err = _call(argv, capsys)
    assert _one_line_error(rc, err, "--duration") is None, err


@pytest.mark.parametrize("content", [
    "[1, 2]",                                                                       # not an object
    '{"course": 5, "depth": 5, "surge": 5}',                                        # not [num, den]
    '{"course": [[0.0], [1, 0.5]], "depth": [[1], [1, 1]], "surge": [[1], [1, 1]]}',  # b = 0
    '{"course": [[NaN], [1, 0.5]], "depth": [[1], [1, 1]], "surge": [[1], [1, 1]]}',  # NaN (Python's json reads it)
    '{"course": [["1"], [1, 0.5]], "depth": [[1], [1, 1]], "surge": [[1], [1, 1]]}',  # a string
    '{"course": [[1], [1, 0.5, 3]], "depth": [[1], [1, 1]], "surge": [[1], [1, 1]]}',  # second order
    '{"course": [[1], [1, 1]], "depth": [[1], [1, 1]]}',                             # a channel missing
    '{"course": [[1], [1, 1]], "depth": [[1], [1, 1]], "surge": [[1], [1, 1]], "roll": [[1], [1, 1]]}',
    "not json",
])
def test_models_json_of_the_wrong_shape_is_one_line(content, tmp_path, capsys, monkeypatch):
    for key in ("CAN_INTERFACE", "CAN_CHANNEL", "CAN_CONFIG"):
        monkeypatch.delenv(key, raising=False)
    f = tmp_path / "models.json"
    f.write_text(content)
    rc, err = _call(["firmware", "--models", str(f), "--out", str(tmp_path), "--start-timeout", "1",
                     "--mavlink", "none"], capsys)
    assert _one_line_error(rc, err, "--models") is None, err


WPL_OK = "0\t1\t6\t16\t0\t0\t0\t0\t36.6000548\t-121.8999318\t-6.096\t1"


@pytest.mark.parametrize("line, word", [
    ("1\t0\t6\t16\t75\t0\t0\t0\t1000\t-121.8999318\t-7.62\t1", "latitude"),
    ("1\t0\t6\t16\t75\t0\t0\t0\t36.6\t-500\t-7.62\t1", "longitude"),
    ("1\t0\t6\t70000\t75\t0\t0\t0\t36.6\t-121.9\t-7.62\t1", "command"),
    ("1\t0\t300\t16\t75\t0\t0\t0\t36.6\t-121.9\t-7.62\t1", "frame"),
    ("1\t2\t6\t16\t75\t0\t0\t0\t36.6\t-121.9\t-7.62\t1", "current"),
    ("1\t0\t6\t16\t75\t0\t0\t0\t36.6\t-121.9\t-7.62\t7", "autocontinue"),
    ("1\t0\t6\t16\t1e39\t0\t0\t0\t36.6\t-121.9\t-7.62\t1", "param1"),
    ("1\t0\t6\t16\t75\t0\t0\t0\t36.6\t-121.9\t-1e300\t1", "z"),
    ("70000\t0\t6\t16\t75\t0\t0\t0\t36.6\t-121.9\t-7.62\t1", "seq"),
])
def test_wpl_values_out_of_range_are_refused_before_connecting(line, word, tmp_path, capsys):
    f = tmp_path / "bad.waypoints"
    f.write_text(f"QGC WPL 110\n{WPL_OK}\n{line}\n")
    rc, err = _call(["gcs", "--connect", f"udpin:127.0.0.1:{free_udp_port()}", "--timeout", "0.5",
                     "--upload", str(f)], capsys)
    assert _one_line_error(rc, err, "--upload") is None and word in err and "line 3" in err, err


def test_wpl_round_trip_keeps_nan_and_inf_params():
    """Non-finite params as format_wpl writes them still read back (the vehicle answers for them)."""
    from hil_bridge.mavlink.items import MissionItem
    from hil_bridge.mavlink.wpl import format_wpl, parse_wpl

    items = (MissionItem(0, 6, 16, 1, 1, 0.0, math.nan, math.inf, -math.inf, 366000548, -1218999318, -6.0),)
    back = parse_wpl(format_wpl(items))
    assert back[0][:5] == items[0][:5] and back[0][8:] == items[0][8:]
    assert math.isnan(back[0].param2) and back[0].param3 == math.inf and back[0].param4 == -math.inf


def _strict(text):
    """json.loads that refuses NaN/Infinity (as jq or a browser would)."""
    def bad(c):
        raise ValueError(f"non-standard JSON constant {c}")
    return json.loads(text, parse_constant=bad)


def test_json_output_has_null_not_nan(capsys):
    """A diverging study (explicit Euler, lambda 1e6, one sub-step) has NaN results: --json prints null."""
    assert cli.main(["study", "network", "--json", "--lam", "1e6", "--integrator", "euler", "--substeps", "1"]) == 0
    d = _strict(capsys.readouterr().out.strip().splitlines()[-1])
    assert d["theta_rel_err_final"] is None and d["energy_final"] is None
    assert all(isinstance(v, float) for v in d["theta_true"])          # finite values are kept as numbers


def test_node_result_and_summary_files_are_strict_json(tmp_path):
    from hil_bridge.nodes.common import write_json
    import numpy as np

    p = write_json(str(tmp_path / "summary.json"), {"a": math.nan, "b": [np.float64(np.inf), 1.5, np.int64(3)],
                                                    "c": {"d": -math.inf, "e": np.array([1.0, np.nan])}})
    assert _strict(open(p).read()) == {"a": None, "b": [None, 1.5, 3], "c": {"d": None, "e": [1.0, None]}}


finite_or_not = st.floats(allow_nan=True, allow_infinity=True)


@settings(max_examples=200, deadline=None)
@given(st.recursive(finite_or_not | st.integers() | st.booleans() | st.none() | st.text(max_size=4),
                    lambda kids: st.lists(kids, max_size=4) | st.dictionaries(st.text(max_size=3), kids, max_size=4),
                    max_leaves=20))
def test_jsonsafe_keeps_finite_values_and_nulls_the_rest(obj):
    from hil_bridge.jsonsafe import dumps

    def expect(x):                         # the independent statement of what must come back
        if isinstance(x, float):
            return x if math.isfinite(x) else None
        if isinstance(x, list):
            return [expect(v) for v in x]
        if isinstance(x, dict):
            return {k: expect(v) for k, v in x.items()}
        return x
    assert _strict(dumps(obj)) == expect(obj)


@settings(max_examples=300, deadline=None)
@given(lo=st.floats(-1e6, 1e6), width=st.floats(0, 1e6), v=st.floats(allow_nan=True, allow_infinity=True),
       lo_open=st.booleans(), hi_open=st.booleans())
def test_number_converter_accepts_exactly_the_finite_values_in_range(lo, width, v, lo_open, hi_open):
    from hil_bridge.commands._args import number

    hi = lo + width
    conv = number(lo, hi, lo_open=lo_open, hi_open=hi_open)
    inside = math.isfinite(v) and (lo < v if lo_open else lo <= v) and (v < hi if hi_open else v <= hi)
    try:
        got = conv(repr(v))
    except argparse.ArgumentTypeError as exc:
        assert not inside and "got" in str(exc)
    else:
        assert inside and got == v


# ---------------------------------------------------------------- the console script

def _script():
    exe = os.path.join(os.path.dirname(sys.executable), "hopfield-auv")
    if not os.path.exists(exe):
        pytest.skip("the hopfield-auv console script is not installed beside this python (pip install -e .)")
    return exe


@pytest.mark.parametrize("args, flag", [
    (["mission", "waypoints", "--duration", "1e308"], "--duration"),
    (["gcs", "--connect", "udpin:127.0.0.1:70000", "--params"], "--connect"),
    (["mission", "waypoints", "--out", "/proc/hopfield-auv-cannot-create"], "--out"),
    (["mission", "waypoints", "--link", "bogus"], "--link"),
])
def test_console_script_one_line_exit_2(args, flag):
    r = subprocess.run([_script(), *args], capture_output=True, text=True, timeout=120)
    assert _one_line_error(r.returncode, r.stderr, flag) is None, r.stderr[-2000:]
    assert r.stdout == ""


def test_console_script_json_is_strict():
    r = subprocess.run([_script(), "study", "network", "--json", "--lam", "1e6", "--integrator", "euler",
                        "--substeps", "1"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    assert _strict(r.stdout.strip().splitlines()[-1])["theta_rel_err_final"] is None


@pytest.mark.parametrize("exc, status, text", [
    (BrokenPipeError(32, "Broken pipe"), 1, None),                       # ``| head``: quiet
    (FileNotFoundError(2, "No such file or directory", "/gone/x.csv"), 1, "/gone/x.csv: No such file"),
    (ValueError("a design input is bad\nsecond line"), 2, "a design input is bad"),
])
def test_errors_from_a_run_are_one_line_with_a_truthful_status(exc, status, text, monkeypatch, capsys):
    real = cli._build_parser

    def raising(args):
        raise exc

    def build():
        parser = real()
        for sp in next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction)).choices.values():
            sp.set_defaults(_run=raising)
        return parser
    monkeypatch.setattr(cli, "_build_parser", build)
    assert cli.main(["trim", "--speed", "2"]) == status
    err = capsys.readouterr().err
    if text is None:
        assert err == ""
    else:
        assert _one_line_error(2, err) is None and text in err, err


def test_bad_param_file_is_refused_naming_the_flag(tmp_path, capsys):
    f = tmp_path / "params.json"
    f.write_text('{"params": {"PF_KX": 99}}')
    rc, err = _call(["mission", "waypoints", "--mavlink", "none", "--duration", "1", "--param-file", str(f)], capsys)
    assert _one_line_error(rc, err, "--param-file") is None and "PF_KX" in err, err


def test_gcs_vehicle_silent_mid_session_is_one_line_exit_1(monkeypatch, capsys):
    """A timeout after the vehicle answered is a failed run (1), not bad input, and no traceback."""
    from hil_bridge.gcs import monitor

    class Silent:                        # answers the heartbeat, then not the parameter list
        closed = False

        def __init__(self, *a, **kw):
            pass

        def wait_vehicle(self, timeout):
            return True

        def list_params(self):
            raise TimeoutError("parameter list incomplete: 3 of 43")

        def close(self):
            Silent.closed = True
    monkeypatch.setattr(monitor, "GroundStation", Silent)
    rc, err = _call(["gcs", "--connect", f"udpin:127.0.0.1:{free_udp_port()}", "--params"], capsys)
    assert rc == 1 and _one_line_error(2, err) is None and "parameter list incomplete" in err, err
    assert Silent.closed                 # the socket is closed on the way out
