"""The C firmware image: ``fw_image.h`` + ``fw_image.c`` for the standalone C firmware (``firmware_py/c/fw.h``).

A board links ``fw.c``, the C step code and ``fw_image.c``, allocates one ``static fw_state`` and calls
``fw_init(&st, &FW_IMAGE)``: no Python, no allocation. ``fw.h`` and ``fw.c`` do not depend on the image: the
enums live in the committed ``layout.h`` (:mod:`firmware_py.targets.fw_api`), ``fw_image.h`` (included by
``fw_image.c`` only) completes fw.h's ``struct fw_image`` (fw.h's six-word ``fw_image_head``, then the data),
and ``fw_image.c`` defines ``FW_IMAGE``, ``FW_IMAGE_BYTES``, the RAM storage ``FW_RAM`` of the arrays the step
writes and the loader ``fw_image_load`` that binds the state's pointers into it. The image is a snapshot of a C-shell vehicle
state (:class:`firmware_py.targets.c_vehicle.NativeVehicleState`) right after :func:`firmware_py.vehicle.init`:
the vehicle's pulled parameters, limits and mission segments, the three channel states with every array the
Python init filled (filter coefficients, theta0, the c-fx32 kernel plans and fixed-point formats), the
parameter values and defaults with their indices.

Written generically: the scalar members come from the ctypes mirrors of :mod:`firmware_py.targets.c_layout`
(each emitted by its ctypes type; the vehicle struct is the build's: ``veh_state_f32``, all float, for c-f32,
``veh_state_fx``, int32 words (the config as words) and int64 counters, for c-fx32, whose channels hold the int32
words W, the int64 scratch B and the const int64 kernel plans K; the fx32 image has no float or double), the arrays are found by following every pointer member of the C structs
to the numpy array the Python init allocated for it (one storage region per array; a region only ``const``
pointers reach stays in the image, in flash). The same ctypes description gives the C typedefs, the C
initializer and the bytes the CRC-32 is taken over, so the three agree by construction; ``fw_init`` checks
magic, version, ``sizeof(fw_image)``, layout ABI, build and CRC (``FW_E_*``). Floats are hex literals
(float32 values with an ``f`` suffix), so the image holds the Python state bit for bit; same input, same
bytes.
"""
from __future__ import annotations

import ctypes
import pathlib
import re
import zlib

import numpy as np

from ..params import PARAMS
from ..targets import c_layout
from ..targets.fw_api import FW_BUILDS, FW_COMMANDS, FW_ERRORS, FW_IMAGE_VERSION, FW_MAGIC, FW_REFUSALS
from ..targets.c_layout import ABI_VERSION, VehicleCStateF32, VehicleCStateFx
from ..targets.fw_host import image_layout_sha, layout_sha
from ..vehicle import control

__all__ = ["FW_MAGIC", "FW_IMAGE_VERSION", "FW_COMMANDS", "FW_REFUSALS", "FW_ERRORS", "FirmwareImage",
           "firmware_image", "write_firmware_image", "layout_sha", "image_layout_sha"]

#: fw_image builds (FW_BUILD_*): the channel struct of each
_BUILDS = {"cf32_state": "F32", "cfx_state": "FX32"}
assert tuple(_BUILDS.values()) == FW_BUILDS
#: arrays control.reset zeroes (besides the scalars of control._RESET_VALUES)
_RESET_ARRAYS = ("ref", "err", "cmd")

_C_OF_CTYPE = {ctypes.c_double: "double", ctypes.c_float: "float", ctypes.c_int64: "int64_t",
               ctypes.c_int32: "int32_t", ctypes.c_uint32: "uint32_t", ctypes.c_uint8: "uint8_t"}
_CTYPE_OF_DTYPE = {np.dtype(np.float64): ctypes.c_double, np.dtype(np.float32): ctypes.c_float,
                   np.dtype(np.int64): ctypes.c_int64, np.dtype(np.int32): ctypes.c_int32,
                   np.dtype(np.uint8): ctypes.c_uint8, np.dtype(np.bool_): ctypes.c_uint8}
#: the vehicle struct of each build: (ctypes mirror, C name, member table)
_VEH_STRUCTS = ((VehicleCStateF32, "veh_state_f32", c_layout._real(c_layout.VEH_STATE, "float")),
                (VehicleCStateFx, "veh_state_fx", c_layout.VEH_STATE_FX))
_TABLES = {"cf32_state": c_layout.CF32_STATE, "cfx_state": c_layout.CFX_STATE,
           **{name: table for _, name, table in _VEH_STRUCTS}}


def _member_types(table) -> dict:
    """{member name: declared C type} of a c_layout member table."""
    out = {}
    for ctype, names, *_ in (row for row in table if not isinstance(row, str)):
        for name in names.split():
            out[re.fullmatch(r"(\w+)", name.split("[")[0])[1]] = ctype
    return out


def _padded(name: str, fields) -> type:
    """A ctypes Structure of ``fields`` with explicit pad bytes (``_padN``): no implicit padding, size a
    multiple of 8, so the x86-64 host, ARM EABI and the CRC see the very same bytes."""
    out, off, npad = [], 0, 0
    for fname, ftype in fields:
        align = ctypes.alignment(ftype)
        if off % align:
            k = align - off % align
            out.append((f"_pad{npad}", ctypes.c_uint8 * k))
            npad, off = npad + 1, off + k
        out.append((fname, ftype))
        off += ctypes.sizeof(ftype)
    if off % 8:
        out.append((f"_pad{npad}", ctypes.c_uint8 * (8 - off % 8)))
    cls = type(name, (ctypes.Structure,), {"_fields_": out})
    assert ctypes.sizeof(cls) == sum(ctypes.sizeof(t) for _, t in out), name
    return cls


def _scalar_fields(struct_cls) -> list:
    return [(n, t) for n, t in struct_cls._fields_ if not n.startswith("p_")]


def _arrays_of(obj) -> list:
    """numpy arrays an object holds: its attributes, dict values, and one level into other attributes."""
    found = []
    for v in vars(obj).values():
        if isinstance(v, np.ndarray):
            found.append(v)
        elif isinstance(v, dict):
            found += [a for a in v.values() if isinstance(a, np.ndarray)]
        elif hasattr(v, "__dict__") and not isinstance(v, (ctypes.Structure, type)):
            found += [a for a in vars(v).values() if isinstance(a, np.ndarray)]
    return found


def _root(a: np.ndarray) -> np.ndarray:
    while isinstance(a.base, np.ndarray):
        a = a.base
    return a


class _Region:
    """One storage array of the firmware: a numpy array of the Python init that pointer members point into."""

    def __init__(self, name, array):
        self.name, self.array = name, array
        self.const = True                      # until a non-const pointer reaches it
        self.ctype = _CTYPE_OF_DTYPE[array.dtype]
        self.data = np.ascontiguousarray(array).ravel()   # what the image stores (all of the array, or a head)

    @property
    def c(self):
        return _C_OF_CTYPE[self.ctype]


class FirmwareImage:
    """The generated image of one C-shell vehicle state: :attr:`header` (fw_image.h), :attr:`source`
    (fw_image.c), :attr:`ram_bytes` / :attr:`rom_bytes` (storage arrays), :attr:`build` ('F32' | 'FX32')."""

    def __init__(self, fw, flash_segments=True):
        self._fw = fw
        ch = [v for v in vars(fw).values() if isinstance(v, ctypes.Structure) and v is not fw._c]
        veh = next(((cls, name) for cls, name, _ in _VEH_STRUCTS if type(getattr(fw, "_c", None)) is cls), None)
        if veh is None:
            raise ValueError("a firmware image needs a C-shell vehicle state (c-f32 or c-fx32 target)")
        self.veh_type, self.veh_c = veh          # veh_state_f32 (the f32 build) or veh_state_fx (the fx32 build)
        chans, seen = [], set()
        for n, _ in self.veh_type._fields_:          # channel structs in the order the vehicle points to them
            if not n.startswith("p_"):
                continue
            addr = getattr(fw._c, n)
            for c in ch:
                if addr and ctypes.addressof(c) == addr and addr not in seen:
                    chans.append((n[2:], c))
                    seen.add(addr)
        if not chans:
            raise ValueError("a firmware image needs a C-shell vehicle state (c-f32 or c-fx32 target)")
        kinds = {type(c) for _, c in chans}
        if len(kinds) != 1:
            raise ValueError("the three channels of a firmware image share one channel build")
        self.ch_type = kinds.pop()
        self.ch_c = next(k for k, v in (("cf32_state", c_layout.F32ChannelState),
                                         ("cfx_state", c_layout.FxChannelState)) if v is self.ch_type)
        self.build = _BUILDS[self.ch_c]
        self.chans = chans
        self.regions = []
        self.binds = []                   # (owner expr, member, C type, region or ('ch', k), element offset)
        roots = {}
        objs = [("veh", fw._c, _arrays_of(fw), self.veh_c)] + \
               [(name, c, _arrays_of(c), self.ch_c) for name, c in chans]
        for owner, st, arrays, cname in objs:
            types = _member_types(_TABLES[cname])
            cands = [_root(a) for a in arrays]
            for fname, _ in type(st)._fields_:
                if not fname.startswith("p_"):
                    continue
                member, addr, ctype = fname[2:], getattr(st, fname), types[fname[2:]]
                if not addr:
                    self.binds.append((owner, member, ctype, None, 0))
                    continue
                k = next((i for i, (_, c) in enumerate(chans) if ctypes.addressof(c) == addr), None)
                if k is not None:
                    self.binds.append((owner, member, ctype, ("ch", k), 0))
                    continue
                root = next((r for r in cands if r.ctypes.data <= addr < r.ctypes.data + max(r.nbytes, 1)), None)
                if root is None:
                    raise ValueError(f"{owner}.{member} points outside every array the Python init allocated")
                if id(root) not in roots:
                    roots[id(root)] = _Region(f"{owner}_{member}", root)
                    self.regions.append(roots[id(root)])
                reg = roots[id(root)]
                off, rem = divmod(addr - root.ctypes.data, root.itemsize)
                assert rem == 0, (owner, member)
                reg.const &= ctype.startswith("const ")
                self.binds.append((owner, member, ctype, reg, off))
        if flash_segments:
            # the mission table: no mission upload in the standalone firmware (it flies its image's mission), so
            # its n_seg rows stay in flash (C only reads seg) instead of MAX_ITEMS + 1 rows in RAM
            seg = "seg" if self.build == "F32" else "seg_q"
            reg, off = next((b[3], b[4]) for b in self.binds if b[0] == "veh" and b[1] == seg)
            if off or sum(b[3] is reg for b in self.binds) != 1:
                raise ValueError(f"veh.{seg} shares its array: it cannot move to flash alone")
            reg.const = True
            reg.data = np.ascontiguousarray(reg.array[:int(fw._c.n_seg)]).ravel()
        if self.build == "F32":
            veh_types = _member_types(_TABLES[self.veh_c])
            self.real = veh_types["sens_in"].rstrip(" *")       # the API's sensor/actuator/telemetry type
            out_reg = next(b[3] for b in self.binds if b[0] == "veh" and b[1] == "out")
            self.vreal = out_reg.c                               # the vehicle arrays' type (the image's dtype)
        else:
            self.real = self.vreal = "int32_t"                   # the integer build: words throughout
        # the vehicle.c instance the native shell calls (vf32f_step, ...): its step and telemetry
        self.fn = fw._cstep.__name__[:-len("_step")]
        self._types()
        self._fill()

    # -------------------------------------------------------------------------------- the ctypes description
    def _types(self):
        self.VehScalars = _padded("fw_veh_scalars", _scalar_fields(self.veh_type))
        self.ChScalars = _padded("fw_ch_scalars", _scalar_fields(self.ch_type))
        order = sorted(range(len(self.regions)), key=lambda i: (-ctypes.sizeof(self.regions[i].ctype), i))
        ram = [self.regions[i] for i in order if not self.regions[i].const]
        rom = [self.regions[i] for i in order if self.regions[i].const]
        self.ram, self.rom = ram, rom
        self.Ram = _padded("fw_ram", [(r.name, r.ctype * max(r.data.size, 1)) for r in ram])
        self.Rom = _padded("fw_rom", [(r.name, r.ctype * max(r.data.size, 1)) for r in rom]) if rom else None
        n_p = len(PARAMS)
        data = [("veh", self.VehScalars), ("ch", self.ChScalars * len(self.chans)), ("ram", self.Ram)]
        data += [("rom", self.Rom)] if rom else []
        # the parameter table's float64 values; the integer build carries their IEEE-754 bits (no double type in
        # its objects: the config the shell uses is in veh as words)
        pt = ctypes.c_double if self.build == "F32" else ctypes.c_int64
        data += [("param_values", pt * n_p), ("param_defaults", pt * n_p)]
        self.Data = _padded("fw_image_data", data)
        hdr = [(k, ctypes.c_uint32) for k in ("magic", "version", "size", "crc32", "abi", "build")]
        self.Image = _padded("fw_image", hdr + [("data", self.Data)])

    def _fill(self):
        fw = self._fw
        d = self.Data()
        for n, _ in _scalar_fields(self.veh_type):
            _set(d.veh, n, getattr(fw._c, n))
        for k, (_, c) in enumerate(self.chans):
            for n, _ in _scalar_fields(self.ch_type):
                _set(d.ch[k], n, getattr(c, n))
        for part, regs in (("ram", self.ram), ("rom", self.rom)):
            for r in regs:
                dst = getattr(getattr(d, part), r.name)
                flat = np.ascontiguousarray(r.data.astype(np.dtype(r.ctype), copy=False))
                ctypes.memmove(dst, flat.ctypes.data, flat.nbytes)
        vals = [float(v) for v in fw.params.values]
        defs = [float(p.default) for p in PARAMS]
        if self.build != "F32":
            vals, defs = (list(np.array(x, np.float64).view(np.int64).tolist()) for x in (vals, defs))
        d.param_values[:] = vals
        d.param_defaults[:] = defs
        img = self.Image()
        img.magic, img.version, img.size = FW_MAGIC, FW_IMAGE_VERSION, ctypes.sizeof(self.Image)
        img.abi, img.build = ABI_VERSION, 1 + FW_BUILDS.index(self.build)
        img.data = d
        img.crc32 = zlib.crc32(bytes(d))
        self.image = img

    @property
    def ram_bytes(self) -> int:
        """Bytes of the RAM storage arrays (fw_ram)."""
        return ctypes.sizeof(self.Ram)

    @property
    def rom_bytes(self) -> int:
        """Bytes of the whole const image (fw_image, flash)."""
        return ctypes.sizeof(self.Image)

    def region_bytes(self) -> dict:
        """{region name: bytes} of every storage array (RAM and flash), for the budget report."""
        return {r.name: r.data.size * ctypes.sizeof(r.ctype) for r in self.regions}

    # ---------------------------------------------------------------------------------------------- the C text
    @property
    def header(self) -> str:
        """Text of ``fw_image.h``: the image's structs, for fw_image.c (fw.h declares what fw.c uses)."""
        b = self.build
        L = [_BANNER.format(what="fw_image.h", doc="the structs of one firmware image"),
             "#ifndef HOPFIELD_AUV_FW_IMAGE_H", "#define HOPFIELD_AUV_FW_IMAGE_H", "",
             f"#define FW_IMAGE_BUILD_{b} 1          /* the build this image is for */",
             f"#ifndef FW_BUILD_{b}",
             f'#error "this firmware image is the {b} build: compile it with -DFW_BUILD_{b}"', "#endif", "",
             "#include <stdint.h>", "", '#include "fw.h"', "",
             f'#define FW_LAYOUT_SHA "{layout_sha()}"    /* of the layout.h it was generated for (image_layout_sha) */',
             ""]
        for cls in (self.VehScalars, self.ChScalars, self.Ram, self.Rom, self.Data):
            if cls is not None:
                L += [_typedef(cls), ""]
        L += ["/* the image: fw_image_head's six words (fw.h), then the data the CRC-32 covers */",
              _typedef(self.Image, tag=True), "", "#endif", ""]
        return "\n".join(L)

    @property
    def source(self) -> str:
        """Text of ``fw_image.c``."""
        L = [_BANNER.format(what="fw_image.c", doc="the image data and its loader"),
             "#include <string.h>", "", '#include "fw_image.h"', "",
             "const fw_image FW_IMAGE = " + _init(self.image, 0) + ";", "",
             "const uint32_t FW_IMAGE_BYTES = (uint32_t)sizeof(fw_image);", "",
             "/* the RAM storage of every array the vehicle and the channels write (fw_image_load binds it) */",
             "static fw_ram FW_RAM;", "",
             "void fw_image_load(FW_VEH_STATE *veh, FW_CH_STATE *ch, const fw_image *img)", "{",
             "    const fw_image_data *d = &img->data;", "    fw_ram *ram = &FW_RAM;", "    int k;"]
        for n, t in _scalar_fields(self.veh_type):
            L.append(_copy("veh->" + n, "d->veh." + n, t))
        L.append("    for (k = 0; k < FW_N_CH; k++) {")
        for n, t in _scalar_fields(self.ch_type):
            L.append("    " + _copy("ch[k]." + n, "d->ch[k]." + n, t))
        L += ["    }", "    *ram = d->ram;"]
        for owner, member, ctype, reg, off in self.binds:
            dst = ("veh->" if owner == "veh" else f"ch[{[c for c, _ in self.chans].index(owner)}].") + member
            if reg is None:
                src = "0"
            elif isinstance(reg, tuple):
                src = f"&ch[{reg[1]}]"
            else:
                src = f"{'d->rom.' if reg.const else 'ram->'}{reg.name} + {off}"
                if reg.const and not ctype.startswith("const "):
                    # a flash table behind a non-const member (seg: C only reads it); through uintptr_t, so
                    # -Wcast-qual builds stay clean
                    src = f"(uintptr_t)({src})"
            L.append(f"    {dst} = ({ctype})({src});")
        L += ["}", "", "void fw_image_reset_scalars(FW_VEH_STATE *veh)", "{"]
        veh_ctypes = dict(self.veh_type._fields_)
        for name, value in control._RESET_VALUES:
            if name in veh_ctypes:           # (the integer build's word state: vfx_reset)
                L.append(f"    veh->{name} = {_c_value(value, veh_ctypes[name])};")
        by = {b[1]: b[3] for b in self.binds if b[0] == "veh"}
        for name in _RESET_ARRAYS:           # through the vehicle's own pointers (bound by fw_image_load)
            if name in by:
                L.append(f"    memset(veh->{name}, 0, sizeof({by[name].c}) * {by[name].data.size});")
        L += ["}", ""]
        return "\n".join(L)


def _set(dst, name, value):
    if isinstance(value, ctypes.Array):
        getattr(dst, name)[:] = value[:]
    else:
        setattr(dst, name, value)


def _typedef(cls, tag: bool = False) -> str:
    lines = []
    for n, t in cls._fields_:
        dims = ""
        while issubclass(t, ctypes.Array):
            dims += f"[{t._length_}]"
            t = t._type_
        c = _C_OF_CTYPE.get(t) or t.__name__
        lines.append(f"    {c} {n}{dims};")
    if tag:                                    # completes fw.h's `typedef struct fw_image fw_image`
        return f"struct {cls.__name__} {{\n" + "\n".join(lines) + "\n};"
    return "typedef struct {\n" + "\n".join(lines) + f"\n}} {cls.__name__};"


def _c_value(v, t) -> str:
    if t is ctypes.c_float:
        v = float(np.float32(v))
        if not np.isfinite(v):
            return "NAN" if v != v else ("INFINITY" if v > 0 else "(-INFINITY)")
        return v.hex() + "f"
    if t is ctypes.c_double:
        v = float(v)
        if not np.isfinite(v):
            return "(double)NAN" if v != v else ("(double)INFINITY" if v > 0 else "(-(double)INFINITY)")
        return v.hex()
    v = int(v)
    if t is ctypes.c_int64:
        return f"INT64_C({v})" if v != -2 ** 63 else "(-INT64_C(9223372036854775807) - 1)"
    if t is ctypes.c_uint32:
        return f"0x{v:08X}u"
    return str(v)


def _init(obj, depth) -> str:
    """C initializer of a ctypes value (struct, array or scalar), by its ctypes type."""
    if isinstance(obj, ctypes.Structure):
        parts = [f".{n} = {_init(getattr(obj, n), depth + 1) if _compound(t) else _c_value(getattr(obj, n), t)}"
                 for n, t in obj._fields_ if not n.startswith("_pad")]
        return _wrap(parts, depth)
    t = obj._type_
    if _compound(t):
        return _wrap([_init(x, depth + 1) for x in obj], depth)
    return _wrap([_c_value(x, t) for x in obj], depth, flat=True)


def _compound(t):
    return issubclass(t, (ctypes.Structure, ctypes.Array))


def _wrap(parts, depth, flat=False):
    pad = "    " * (depth + 1)
    if flat:                                  # numbers: several a line, wrapped at ~116 columns
        lines, cur = [], ""
        for p in parts:
            if cur and len(pad) + len(cur) + len(p) + 2 > 116:
                lines.append(pad + cur.rstrip())
                cur = ""
            cur += p + ", "
        lines.append(pad + cur.rstrip().rstrip(","))
        return "{\n" + "\n".join(lines) + "\n" + "    " * depth + "}"
    return "{\n" + ",\n".join(pad + p for p in parts) + "\n" + "    " * depth + "}"


def _copy(dst, src, t) -> str:
    if issubclass(t, ctypes.Array):
        return f"    memcpy({dst}, {src}, sizeof {dst});"
    return f"    {dst} = {src};"


_BANNER = """/* {what}: {doc}. GENERATED by firmware_py/design/fw_image.py
 * (`hopfield-auv image waypoints|schedule --firmware DIR --target T`). DO NOT EDIT: regenerate it.
 * The structs mirror the tables of firmware_py/targets/c_layout.py, pointer-free (fw_image_load sets the
 * pointers) and with explicit pad bytes, so the host, the MCU and the CRC see the same bytes. */"""


def firmware_image(fw, flash_segments: bool = True) -> FirmwareImage:
    """The C image of a C-shell vehicle state freshly made by :func:`firmware_py.vehicle.init` (no step run).

    ``flash_segments``: the mission table's n_seg rows stay in the const image (the standalone firmware has no
    mission upload); False copies the whole preallocated table (MAX_ITEMS + 1 rows) into RAM.

    Raises
    ------
    ValueError
        Not a C-shell state (the image is a snapshot of the C structs), or a pointer the generator cannot
        follow to an array of the Python init.
    """
    if getattr(fw, "tick", 0) != 0:
        raise ValueError("a firmware image is taken from a freshly initialized state (tick 0)")
    if fw.params.version != fw.param_version:
        raise ValueError("the parameter table changed since the last pick-up: the image would miss it")
    return FirmwareImage(fw, flash_segments)


def write_firmware_image(fw, out_dir, flash_segments: bool = True) -> list:
    """Write ``fw_image.h`` and ``fw_image.c`` of ``fw`` into ``out_dir`` (created); returns the two paths."""
    im = firmware_image(fw, flash_segments)
    d = pathlib.Path(out_dir)
    d.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, text in (("fw_image.h", im.header), ("fw_image.c", im.source)):
        p = d / name
        p.write_text(text, encoding="utf-8")
        paths.append(p)
    return paths
