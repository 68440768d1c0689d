"""Send a calibration back to the device — only on ``--send`` or a click.

- MotionCal boards: the 68-byte packet of :mod:`ecompass.export.motioncal`
  over the serial port (or the TCP/UDP stream the lines came on).
- MAVLink autopilots: the parameters of :mod:`ecompass.export.px4` or
  :mod:`ecompass.export.ardupilot`, each written with ``PARAM_SET`` and read
  back from the autopilot's ``PARAM_VALUE``; every parameter that did not
  stick is reported.
"""
from __future__ import annotations

import queue
import time

import numpy as np

from ..errors import UserError
from ..export import ardupilot, motioncal, px4

#: Seconds to wait for each parameter's PARAM_VALUE.
PARAM_TIMEOUT_S = 2.0
#: Relative difference below which a read-back value counts as the one sent (float32 rounding).
PARAM_RTOL = 1e-5


def send_motioncal(source, cal) -> list[str]:
    """Write the MotionCal packet for ``cal`` to ``source``; returns report lines."""
    nums, *_rest = motioncal.numbers(cal)
    warnings = _rest[3]
    pkt = motioncal.packet(nums["V"], nums["B"], nums["invW"])
    source.write(pkt)
    out = [f"sent MotionCal's {len(pkt)}-byte calibration packet to {source.describe()} "
           f"(V = [{', '.join(f'{x:.2f}' for x in nums['V'])}] uT, B = {nums['B']:.2f} uT)"]
    out += ["warning: " + w for w in warnings]
    return out


def send_mavlink(source, cal, autopilot: str | None = None, instance: int = 0) -> list[str]:
    """Write the parameters for ``cal`` with PARAM_SET, read each back and compare.

    Returns
    -------
    list of str
        Report lines; those of a parameter that did not stick start with ``error:``.
    """
    ap = autopilot or source.autopilot
    if ap not in ("px4", "ardupilot"):
        raise UserError("--autopilot: the autopilot did not say whether it is PX4 or ArduPilot (no HEARTBEAT "
                        "yet); give --autopilot px4 or --autopilot ardupilot")
    mod = px4 if ap == "px4" else ardupilot
    nums = mod.numbers(cal, instance=instance)[0]
    lines, bad = [], 0
    for name, value in nums.items():
        while True:                      # drop read-backs of earlier parameters
            try:
                source.params.get_nowait()
            except queue.Empty:
                break
        source.set_param(name, value)
        got = _wait_param(source, name)
        if got is None:
            source.request_param(name)
            got = _wait_param(source, name)
        if got is None:
            bad += 1
            lines.append(f"error: {name}: sent {value:.6g}, no PARAM_VALUE came back within "
                         f"{2 * PARAM_TIMEOUT_S:.0f} s")
        elif not np.isclose(got, value, rtol=PARAM_RTOL, atol=1e-6):
            bad += 1
            lines.append(f"error: {name}: sent {value:.6g}, the autopilot reads back {got:.6g} (did not stick)")
        else:
            lines.append(f"{name} = {value:.6g} (read back)")
    head = f"{ap}: wrote {len(nums)} parameters with PARAM_SET; " + \
        ("all read back equal" if bad == 0 else f"{bad} did not stick")
    return [head] + lines


def _wait_param(source, name):
    end = time.monotonic() + PARAM_TIMEOUT_S
    while time.monotonic() < end:
        if not source.reader_running:
            source.read(0.05)             # nobody else reads the link now: pump it here
        try:
            m = source.params.get(timeout=0.05)
        except queue.Empty:
            continue
        pid = m.param_id.decode() if isinstance(m.param_id, bytes) else m.param_id
        if pid.rstrip("\x00") == name:
            return float(m.param_value)
    return None


def send(source, cal, autopilot=None, instance=0) -> list[str]:
    """Send ``cal`` the way the source's device understands."""
    from .mavlink import MavlinkSource

    if isinstance(source, MavlinkSource):
        return send_mavlink(source, cal, autopilot, instance)
    return send_motioncal(source, cal)
