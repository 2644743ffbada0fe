"""Helpers shared by the processor-in-the-loop tests."""
import can


def firmware_frames(path):
    """(ID, payload without the E2E CRC byte and alive counter) of every frame the firmware sent, from its first
    actuators on, in a run directory's ``can.log`` (the announcements before tick 0 depend on timing: how many went
    out before the plant's first HIL_SYNC)."""
    out, started = [], False
    for m in can.LogReader(str(path)):
        if m.is_rx and m.arbitration_id == 0x200:
            started = True
        if m.is_rx and started:
            d = bytearray(m.data)
            d[1] &= 0xF0
            out.append((m.arbitration_id, bytes(d[1:])))
    return out
