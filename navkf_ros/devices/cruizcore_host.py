"""
Host side of the CruizCore link, without I/O: bytes in, published-convention samples out.

:class:`CruizCoreHost` is what the ``gyro_driver`` node does between reading the port and
building messages: parse, apply the sign convention and scale, unwrap the device's
angle into a continuous yaw (:mod:`navkf_ros.devices.angle_unwrap`: the wrap period is
found from the packets' rate unless it is given), and stamp each sample with its arrival
time. It is pure, so it is tested with the emulator's bytes and no ROS. The port itself
and its retry schedule are :mod:`navkf_ros.devices.serial_port`.
"""

from __future__ import annotations

import math
from typing import List, NamedTuple, Optional

from navkf_ros.devices.angle_unwrap import RateCheckedUnwrapper
from navkf_ros.devices.cruizcore import ANGLE_LSB_DEG, CruizCoreParser, GyroReading

_NS = 1_000_000_000
# When several packets arrive in one read, stamps never collide: at least this apart.
_MIN_STAMP_STEP_NS = 1_000
# A clock step back by more than this (e.g. a simulated clock restarting) re-bases stamps.
_CLOCK_JUMP_BACK_NS = _NS


class HostSample(NamedTuple):
    """
    One sample as the driver publishes it.

    ``rate_rad_s`` and ``yaw_rad`` are in the published convention (counter-clockwise
    positive when ``invert`` is true), scaled; ``yaw_rad`` is continuous across the
    device's wrap. ``reading`` is the raw device sample (device convention).
    """

    stamp_ns: int
    rate_rad_s: float
    yaw_rad: float
    reading: GyroReading


class CruizCoreHost:
    """
    Parse the device stream and turn it into published-convention samples.

    Parameters
    ----------
    rate_hz
        The device's output rate; used to spread the stamps of packets that arrive in
        one read (the last one gets the arrival time, each earlier one a period less).
    invert
        Negate the device's clockwise-positive values (REP 103 wants counter-clockwise).
    scale
        Factor applied to rate and yaw (a scale-factor correction; 1.0 for none).
    angle_wrap_deg
        0 (the default): the wrap period is detected from the rate at the first wrap
        (:class:`~navkf_ros.devices.angle_unwrap.RateCheckedUnwrapper`, available as
        :attr:`unwrapper`). Otherwise the device angle is known to wrap over
        ``[-angle_wrap_deg, angle_wrap_deg)``, i.e. with a period of
        ``2 * angle_wrap_deg`` (180 for a +/-180 deg unit), and the rate is not used.

    """

    def __init__(self, rate_hz: float = 100.0, invert: bool = True, scale: float = 1.0,
                 angle_wrap_deg: float = 0.0) -> None:
        if not (math.isfinite(rate_hz) and rate_hz > 0.0):
            raise ValueError(f'rate_hz must be positive, got {rate_hz!r}')
        if not (math.isfinite(scale) and scale > 0.0):
            raise ValueError(f'scale must be positive, got {scale!r}')
        if not (math.isfinite(angle_wrap_deg)
                and (angle_wrap_deg == 0.0 or angle_wrap_deg >= 100 * ANGLE_LSB_DEG)):
            raise ValueError(f'angle_wrap_deg must be 0 (automatic) or >= 1, '
                             f'got {angle_wrap_deg!r}')
        self.parser = CruizCoreParser()
        self._period_ns = int(round(_NS / rate_hz))
        self._gain = (-1.0 if invert else 1.0) * scale
        fixed = int(round(2.0 * angle_wrap_deg / ANGLE_LSB_DEG)) if angle_wrap_deg else None
        #: The angle unwrapper (its period, wraps and refused jumps go to diagnostics).
        self.unwrapper = RateCheckedUnwrapper(fixed)
        self._last_stamp_ns: Optional[int] = None
        self.last_arrival_ns: Optional[int] = None

    @property
    def period_ns(self) -> int:
        """Return the nominal sample period [ns]."""
        return self._period_ns

    def reset_yaw(self) -> None:
        """Restart the unwrapped yaw from the next device angle (after a device reset)."""
        self.unwrapper.reset()

    def reset_link(self) -> None:
        """Drop a partial packet (after the port was reopened); yaw continuity is kept."""
        self.parser.reset()

    def process(self, data: bytes, arrival_ns: int) -> List[HostSample]:
        """Feed bytes read at ``arrival_ns`` [ns]; return the samples they completed."""
        readings = self.parser.feed(data)
        if not readings:
            return []
        self.last_arrival_ns = arrival_ns
        last = self._last_stamp_ns
        if last is not None and arrival_ns < last - _CLOCK_JUMP_BACK_NS:
            last = None
        n = len(readings)
        gain = self._gain
        update = self.unwrapper.update
        out: List[HostSample] = []
        for i, r in enumerate(readings):
            stamp = arrival_ns - (n - 1 - i) * self._period_ns
            if last is not None and stamp < last + _MIN_STAMP_STEP_NS:
                stamp = last + _MIN_STAMP_STEP_NS
            last = stamp
            yaw = gain * update(r.angle_raw, r.rate_raw, stamp)
            out.append(HostSample(stamp, gain * r.rate_rad_s, yaw, r))
        self._last_stamp_ns = last
        return out
