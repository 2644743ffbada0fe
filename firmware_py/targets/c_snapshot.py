"""TEMPORARY (slice E, until slice D's C image generator lands): a C image that is a snapshot of the C state.

The C vehicle shell's state (:class:`~firmware_py.targets.c_vehicle.NativeVehicleState`: the ``veh_state``
struct, three channel structs and the numpy buffers they point into) is written as C data: every memory region
as 8-byte words, and a table of the pointer fields to rebase onto the RAM copies. With
:file:`firmware_py/c/tmp_adapter/fw_adapter.c` this gives the API of ``fw.h`` (``fw_init``, ``fw_step``,
``fw_command``, ``fw_telemetry``) over today's :file:`vehicle.c`, so the firmware node runs stand-alone on the
host. The snapshot holds host pointers and struct layouts: host builds only (x86-64), never the MCU.
"""
from __future__ import annotations

import ctypes

import numpy as np

__all__ = ["snapshot_sources"]


def _regions(state):
    """[(address, nbytes, name)] of every memory block the C step reads or writes, overlaps merged."""
    from .c_layout import F32ChannelState

    blocks = [(ctypes.addressof(state._c), ctypes.sizeof(state._c), "veh")]
    for k, v in vars(state).items():
        if k.startswith("_arr_") and isinstance(v, np.ndarray):
            base = v
            while isinstance(base.base, np.ndarray):
                base = base.base
            blocks.append((base.ctypes.data, base.nbytes, k[5:]))
    for name in ("crs", "dep", "spd"):
        ch = vars(state)["_chan_" + name]
        blocks.append((ctypes.addressof(ch), ctypes.sizeof(ch), name))
        if isinstance(ch, F32ChannelState):
            arrays = [ch.buf]
        else:
            arrays = [ch.buf, ch.overflow.counts, ch.theta, ch.theta_scale]
        for a in arrays:
            base = a
            while isinstance(base.base, np.ndarray):
                base = base.base
            blocks.append((base.ctypes.data, base.nbytes, name + "_buf"))
    blocks.sort()
    merged = []
    for a, n, name in blocks:
        if merged and a < merged[-1][0] + merged[-1][1]:
            m = merged[-1]
            merged[-1] = (m[0], max(m[1], a + n - m[0]), m[2])
        else:
            merged.append((a, max(n, 8), name))
    return merged


def _structs(state):
    """[(ctypes struct instance)] of the veh state and its three channels (their pointer fields get rebased)."""
    return [state._c] + [vars(state)["_chan_" + n] for n in ("crs", "dep", "spd")]


def snapshot_sources(state) -> tuple[str, str]:
    """(fw_image.h, fw_image.c) of a :class:`NativeVehicleState` as it is now (after init: tick 0, BOOT).

    Parameters
    ----------
    state : firmware_py.targets.c_vehicle.NativeVehicleState

    Returns
    -------
    (str, str)
        Header (build defines, FW_REAL) and the image data.
    """
    regions = _regions(state)
    target = state.image.target
    f32 = target == "c-f32"
    dt = np.dtype(state.dtype)
    step = {("c-f32", "float32"): "vf32f_step", ("c-f32", "float64"): "vf32d_step",
            ("c-fx32", "float64"): "vfxd_step"}[(target, dt.name)]

    def find(addr):
        for i, (a, n, _) in enumerate(regions):
            if a <= addr < a + n or (addr == a + n and n == 0):
                return i, addr - a
        for i, (a, n, _) in enumerate(regions):
            if addr == a + n:          # one past the end (an empty trailing array)
                return i, addr - a
        raise ValueError(f"snapshot: pointer 0x{addr:x} outside every known region")

    fixups = []
    for s in _structs(state):
        sa = ctypes.addressof(s)
        ri, ro = find(sa)
        for fname, ftype in type(s)._fields_:
            if not fname.startswith("p_"):
                continue
            addr = getattr(s, fname)
            if not addr:
                continue
            off = getattr(type(s), fname).offset
            ti, to = find(addr)
            fixups.append((ri, ro + off, ti, to))
    veh_region = find(ctypes.addressof(state._c))
    if veh_region[1] != 0:
        raise ValueError("snapshot: the veh_state struct must start its region")
    h = [f"""/* fw_image.h: GENERATED (temporary snapshot image, firmware_py/targets/c_snapshot.py) for {target}. */
#ifndef HOPFIELD_AUV_FW_IMAGE_H
#define HOPFIELD_AUV_FW_IMAGE_H
#define {'FW_BUILD_F32' if f32 else 'FW_BUILD_FX32'} 1
typedef {'float' if f32 else 'double'} FW_REAL;
typedef {'float' if dt == np.float32 else 'double'} FW_VREAL;   /* the vehicle shell's array dtype */
#define FW_VEH_STEP {step}
#endif
"""]
    c = ["/* fw_image.c: GENERATED (temporary snapshot image, firmware_py/targets/c_snapshot.py). */",
         '#include "fw.h"', '#include "vehicle.h"', ""]
    for i, (a, n, name) in enumerate(regions):
        words = (n + 7) // 8
        raw = ctypes.string_at(a, n) + b"\0" * (8 * words - n)
        vals = np.frombuffer(raw, dtype="<u8")
        body = ",".join(f"0x{int(v):x}u" for v in vals)
        c.append(f"static const uint64_t I{i}[{words}] = {{{body}}};  /* {name} */")
        c.append(f"static uint64_t R{i}[{words}];")
    n = len(regions)
    c.append(f"static const uint64_t *const INIT[{n}] = {{{', '.join(f'I{i}' for i in range(n))}}};")
    c.append(f"static uint64_t *const RAM[{n}] = {{{', '.join(f'R{i}' for i in range(n))}}};")
    c.append(f"static const uint32_t WORDS[{n}] = {{{', '.join(str((r[1] + 7) // 8) for r in regions)}}};")
    c.append(f"static const fw_fixup FIX[{len(fixups)}] = {{"
             + ", ".join(f"{{{a}, {b}, {t}, {o}}}" for a, b, t, o in fixups) + "};")
    c.append(f"const fw_image FW_IMAGE = {{{n}, {len(fixups)}, {veh_region[0]}, INIT, RAM, WORDS, FIX}};")
    return h[0], "\n".join(c) + "\n"
