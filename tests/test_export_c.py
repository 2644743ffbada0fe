"""C header export: gcc compiles it and the doubles it holds are the image's, bit for bit."""
import shutil
import subprocess

import numpy as np
import pytest

from firmware_py.design import ChannelSpec, build_image
from firmware_py.design.export_c import channel_header, vehicle_header

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")


def _compile_and_run(tmp_path, header, main_body):
    (tmp_path / "img.h").write_text(header)
    (tmp_path / "main.c").write_text('#include <stdio.h>\n#include "img.h"\nint main(void){\n' + main_body + "return 0;}\n")
    exe = tmp_path / "a.out"
    r = subprocess.run(["gcc", "-std=c99", "-Wall", "-Wextra", "-Werror", "-Wno-unused-const-variable",
                        "-o", str(exe), str(tmp_path / "main.c"), "-lm"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    return subprocess.run([str(exe)], capture_output=True, text=True, timeout=30).stdout.split()


def test_channel_header_holds_the_exact_doubles(tmp_path):
    im = build_image(ChannelSpec(n_order=3, ref_bw_rad_s=1, obs_bw_rad_s=2, theta0=(0.1,) * 7, model_num=(-0.12,),
                                 model_den=(1, .07, .04, 0), gp_beta=0.2, ts_s=0.1, u_min=-30, u_max=30))
    body = ("for (int i = 0; i < DEP_F_PHI_ROWS * DEP_F_PHI_COLS; i++) printf(\"%a\\n\", DEP_F_PHI[i]);\n"
            "for (int i = 0; i < DEP_N_PARAMS; i++) printf(\"%a\\n\", DEP_THETA0[i]);\n"
            "printf(\"%a\\n%a\\n\", DEP_TC_DECAY, DEP_GP_MIN_ABS);\n")
    out = _compile_and_run(tmp_path, channel_header(im, "dep"), body)
    want = list(im.f_phi.ravel()) + list(im.theta0) + [im.tc_decay, im.gp_min_abs]
    got = [float.fromhex(s) for s in out]
    assert len(got) == len(want)
    assert all(g == w for g, w in zip(got, want))   # bit for bit


def test_vehicle_header_compiles_with_all_channels(tmp_path):
    from firmware_py.params import ParamTable
    from firmware_py.vehicle import MissionStore, thesis_waypoints
    from firmware_py.design.vehicle_image import build_vehicle_image
    p = ParamTable()
    img = build_vehicle_image(p, MissionStore.waypoints(thesis_waypoints()), 0.1)
    body = ('printf("%a %a %a %d\\n", AUV_COURSE_THETA0[2], AUV_DEPTH_THETA0[2], AUV_SURGE_THETA0[2], AUV_SEGMENTS_ROWS);\n'
            'printf("%a\\n", AUV_PARAM_VALUES[AUV_PARAM_PF_KY]);\n')
    out = _compile_and_run(tmp_path, vehicle_header(img), body)
    assert float.fromhex(out[0]) == img.channels["course"].theta0[2]
    assert float.fromhex(out[2]) == img.channels["surge"].theta0[2]
    assert int(out[3]) == img.segments.shape[0]
    assert float.fromhex(out[4]) == p.get("PF_KY")


def test_image_command_writes_json_that_reloads_exactly(tmp_path):
    import sys
    from firmware_py.design import ChannelImage
    out = tmp_path / "lin.json"
    r = subprocess.run([sys.executable, "-m", "hil_bridge.cli", "image", "linear", "--json", str(out),
                        "--header", str(tmp_path / "lin.h")], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    im = ChannelImage.from_json(out.read_text())
    assert im.to_json() == out.read_text() and im.n_params == 7
    assert "LINEAR_F_PHI" in (tmp_path / "lin.h").read_text()
