"""The generated C layout header (firmware_py/c/layout.h) is current, and the C code agrees with its mirrors."""
import ctypes
import re
import shutil

import pytest

from firmware_py.targets import c_build, c_layout
from firmware_py.vehicle.layout import ACTUATOR_FIELDS, SENSOR_FIELDS, TELEMETRY_FIELDS, Fault, Mode


def test_committed_header_is_current():
    committed = c_layout.HEADER.read_text()
    assert committed == c_layout.header_text(), (
        f"firmware_py/c/layout.h is stale (the Python layout tables changed): regenerate it with "
        f"`{c_layout.REGENERATE}` and commit it")


def test_header_says_generated():
    assert "GENERATED" in c_layout.HEADER.read_text().splitlines()[0]
    assert "DO NOT EDIT" in c_layout.HEADER.read_text()


def _enum_values(text):
    return {m.group(1): int(m.group(2)) for m in re.finditer(r"\b([A-Z][A-Z0-9_]*) = (-?\d+)", text)}


def test_header_carries_the_python_tables():
    v = _enum_values(c_layout.header_text())
    assert (v["VEH_N_SENS"], v["VEH_N_ACT"], v["VEH_N_TELEM"]) == (
        len(SENSOR_FIELDS), len(ACTUATOR_FIELDS), len(TELEMETRY_FIELDS))
    assert v["VEH_S_Z_FT"] == SENSOR_FIELDS.index("z_ft")
    assert v["VEH_T_PARAM_VERSION"] == TELEMETRY_FIELDS.index("param_version")
    assert all(v[f"VEH_{m.name}"] == int(m) for m in Mode)
    assert all(v[f"VEH_F_{f.name}"] == int(f) for f in Fault if int(f))
    assert v["CFX_NOFF"] == len(c_layout.FX_OFF) and v["CFX_NK"] == len(c_layout.FX_KERNELS)


def test_hand_written_headers_hold_no_layout():
    """The structs and enums live in layout.h only: the other headers include it."""
    for name in ("channel_f32.h", "channel_fx.h", "vehicle.h"):
        text = (c_build.SRC_DIR / name).read_text()
        assert '#include "layout.h"' in text
        assert "typedef struct" not in text and "enum {" not in text, name


@pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")
def test_c_structs_have_the_mirror_sizes():
    lib = c_build.lib()         # raises NativeBuildError on a size mismatch
    assert lib.cf32_sizeof() == ctypes.sizeof(c_layout.F32ChannelState)
    assert lib.cfx_sizeof() == ctypes.sizeof(c_layout.FxChannelState)
    assert lib.veh_sizeof_fx() == ctypes.sizeof(c_layout.VehicleCStateFx)
    assert lib.veh_sizeof_f32() == ctypes.sizeof(c_layout.VehicleCStateF32)


def test_stale_header_refuses_to_load(monkeypatch):
    monkeypatch.setattr(c_build, "_LIB", None)
    monkeypatch.setattr(c_layout, "header_text", lambda: "/* something else */\n")
    with pytest.raises(c_build.NativeBuildError, match="layout.h is stale.*python -m firmware_py.targets.c_layout"):
        c_build.lib()


def test_cache_key_covers_layout_h():
    assert "layout.h" in c_build._HEADERS
