"""Between-ticks channel rebuild: the answer to the vehicle's rebuild request (the vehicle designs no image).

:func:`apply_params` (the node, the runner or the MAVLink endpoint call it between ticks) maps the changed
rebuild parameters (:func:`~firmware_py.vehicle.firmware.rebuild_request`) to the channels whose images hold
them, designs those for the live parameters and hands them in.
"""
from __future__ import annotations

from ..vehicle.firmware import install_channel_images, rebuild_request
from .vehicle_image import CHANNEL_PREFIX, build_channel_image

__all__ = ["apply_params"]

#: parameters outside a channel's prefix that channel images hold (actuator limits, adaptation options)
_SHARED = {"ACT_SURF_MAX": ("course", "depth"), "ACT_RPM_MIN": ("surge",), "ACT_RPM_MAX": ("surge",),
           "ADP_SAT_FREEZE": ("course", "depth", "surge"), "ADP_INTEGRATOR": ("course", "depth", "surge"),
           "ADP_SUBSTEPS": ("course", "depth", "surge")}


def apply_params(state, params=None) -> tuple:
    """Between ticks: pick up parameter changes; rebuild channel images whose constants changed.

    A rebuilt channel gets a fresh filter state with theta0 of the new image (its initial model is
    unchanged). Returns (ok, reason); on a design error nothing changes.
    """
    rebuild = set()
    for name in rebuild_request(state, params):
        rebuild.update(_SHARED.get(name) or (ch for ch, pre in CHANNEL_PREFIX.items() if name.startswith(pre + "_")))
    try:
        new = {ch: build_channel_image(state.params, ch, state.models[ch], state.ts, state.image.target)
               for ch in rebuild}
    except ValueError as exc:
        return False, str(exc)
    install_channel_images(state, new)
    return True, ("rebuilt " + ", ".join(sorted(rebuild))) if rebuild else ""
