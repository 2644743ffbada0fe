"""RAM and flash of the standalone C firmware's state and image, per C build and mission: ``sizeof(fw_state)``
(the board's one static state) plus the image's RAM storage ``FW_RAM`` (fw_image.c: the arrays the vehicle and
the channels write; together every byte of RAM the firmware owns besides the stack) and ``sizeof(fw_image)``
(the const image in flash), measured from the compilers (``nm -S`` of an object defining one of each), on the
host (x86-64 gcc) and the Cortex-M (arm-none-eabi-gcc: M4F for the f32 build, M3 for fx32), with the largest
storage arrays of the image. Prints one JSON object.

    python benchmarks/bench_fw_ram.py [--missions waypoints,schedule]
"""
import argparse
import json
import pathlib
import shutil
import subprocess
import sys
import tempfile

from firmware_py.design.fw_image import firmware_image, write_firmware_image
from firmware_py.targets import c_build
from firmware_py.targets.registry import TARGETS
from hil_bridge.scenarios.missions import MISSIONS, mission_setup

_PROBE = '#include "fw.h"\nfw_state FWS;\n'
_CPU = {"F32": ["-mcpu=cortex-m4", "-mthumb", "-mfloat-abi=hard", "-mfpu=fpv4-sp-d16"],
        "FX32": ["-mcpu=cortex-m3", "-mthumb", "-mfloat-abi=soft"]}


def _sizes(cc, flags, image_dir, tmp):
    """{symbol: bytes} of FWS (fw_state), FW_IMAGE (fw_image) and FW_RAM (its RAM storage), from nm -S of compiled
    objects."""
    probe = pathlib.Path(tmp) / "probe.c"
    probe.write_text(_PROBE)
    out = {}
    nm = cc.replace("gcc", "nm")
    build = "-DFW_BUILD_" + (image_dir / "fw_image.h").read_text().split("#define FW_IMAGE_BUILD_")[1].split()[0]
    for src, syms in ((probe, ("FWS",)), (image_dir / "fw_image.c", ("FW_IMAGE", "FW_RAM"))):
        obj = pathlib.Path(tmp) / (src.stem + ".o")
        subprocess.run([cc, "-std=c99", "-O2", *flags, build, "-I", str(image_dir), "-I", str(c_build.SRC_DIR), "-c",
                        str(src), "-o", str(obj)], check=True, capture_output=True, timeout=120)
        for line in subprocess.run([nm, "-S", str(obj)], check=True, capture_output=True, text=True).stdout.split("\n"):
            parts = line.split()
            if len(parts) == 4 and parts[3] in syms:
                out[parts[3]] = int(parts[1], 16)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--missions", default=",".join(MISSIONS))
    args = ap.parse_args(argv)
    rows = []
    arm = shutil.which("arm-none-eabi-gcc") is not None
    for kind in args.missions.split(","):
        for tg in (t for t in TARGETS.values() if t.c_shell):
            _, _, fw = mission_setup(kind, 0.1, target=tg.name)
            im = firmware_image(fw)
            with tempfile.TemporaryDirectory() as tmp:
                write_firmware_image(fw, tmp)
                d = pathlib.Path(tmp)
                row = {"mission": kind, "target": tg.name, "build": im.build}
                host = _sizes("gcc", [], d, tmp)
                row["host_state_bytes"] = host["FWS"] + host["FW_RAM"]
                row["host_image_bytes"] = host["FW_IMAGE"]
                if arm:
                    mcu = _sizes("arm-none-eabi-gcc", _CPU[im.build], d, tmp)
                    row["mcu_state_bytes"] = mcu["FWS"] + mcu["FW_RAM"]      # fw_state + FW_RAM
                    row["mcu_image_bytes"] = mcu["FW_IMAGE"]
                row["ram_arrays_bytes"] = im.ram_bytes
                big = sorted(im.region_bytes().items(), key=lambda kv: -kv[1])[:6]
                row["largest_arrays"] = dict(big)
            rows.append(row)
    json.dump({"rows": rows, "goal_ram_bytes": 16 * 1024}, sys.stdout, indent=1)
    sys.stdout.write("\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
