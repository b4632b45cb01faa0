"""
Unwrap the CruizCore's angle output without knowing its wrap period.

Pure code (no I/O, no rclpy). The R1001E's angle range is undocumented: a unit may wrap
over +/-180 deg (period 360 deg) or at the int16 limit, +/-327.68 deg (period 655.36 deg).
Unwrapping with the wrong period turns every wrap into a permanent jump of the yaw
(720 - 655.36 = 64.64 deg). :class:`RateCheckedUnwrapper` does not guess: a step of the
angle between two packets larger than :data:`JUMP_THRESHOLD_DEG` is compared with what the
packets' rate field says the robot turned over the interval (the mean of the two rates
times the time between the packets), and the candidate ``step - k * P`` (``P`` in
:data:`CANDIDATE_PERIODS_LSB`, ``k`` a whole number) that agrees with it is taken. The
first wrap so resolved fixes the period for the rest of the run (it is then
:attr:`RateCheckedUnwrapper.period_deg`). A jump that agrees with no candidate, or with
more than one, is refused: the yaw then advances by the rate's estimate instead, and
the jump is counted and kept in :attr:`RateCheckedUnwrapper.last_jump` for diagnostics.

Steps up to :data:`JUMP_THRESHOLD_DEG` are taken as they are, without looking at the
rate: a normal step between packets is a few degrees, and arrival stamps that a busy
host delays cannot then cause a false alarm. So the unwrapping assumes the robot turns
less than 90 deg between two packets that arrive (with the largest rate the packet can
carry, 327.67 deg/s, that is more than a quarter second of lost packets).

With a fixed period (``angle_wrap_deg`` of ``gyro_driver``) the rate is not used: every
step is taken modulo the period, as a classic unwrapper does.

All values are in the device's units and sign: angle and rate words as int16 LSB (0.01 deg
and 0.01 deg/s), stamps in ns.
"""

from __future__ import annotations

from typing import NamedTuple, Optional, Sequence, Tuple

from navkf_ros.devices.cruizcore import ANGLE_LSB_DEG, ANGLE_LSB_RAD

#: The wrap periods a CruizCore may have, in angle LSB: 360 deg and the int16 span.
PERIOD_360_LSB = 36000
PERIOD_INT16_LSB = 65536
CANDIDATE_PERIODS_LSB: Tuple[int, ...] = (PERIOD_360_LSB, PERIOD_INT16_LSB)
#: Steps of the angle up to this size are taken as they are (no wrap).
JUMP_THRESHOLD_DEG = 90.0
#: Agreement needed between a candidate step and the rate's estimate: this much ...
TOLERANCE_DEG = 15.0
#: ... plus this fraction of the estimate (a longer gap, a less certain estimate) ...
TOLERANCE_FRACTION = 0.25
#: ... but never more than this fraction of the distance between two candidates, so that
#: no two candidates can both agree.
TOLERANCE_MAX_FRACTION_OF_GAP = 0.45

_NS = 1_000_000_000
_LSB_PER_DEG = 1.0 / ANGLE_LSB_DEG


class Jump(NamedTuple):
    """
    A jump of the angle the rate could not explain (kept for diagnostics).

    ``step_deg`` is the raw step between the two packets, ``expected_deg`` the rate's
    estimate over ``interval_s``, ``stamp_ns`` the stamp of the packet after the jump.
    """

    stamp_ns: int
    step_deg: float
    expected_deg: float
    interval_s: float


def _min_gap_lsb(periods: Sequence[int], max_k: int) -> float:
    """Smallest distance between two distinct multiples k*P (|k| <= max_k) of the periods."""
    values = sorted({k * p for p in periods for k in range(-max_k, max_k + 1)})
    return float(min(b - a for a, b in zip(values, values[1:])))


class RateCheckedUnwrapper:
    """
    Continuous angle from the device's wrapping angle, checked against its rate.

    Parameters
    ----------
    fixed_period_lsb
        ``None`` (automatic: the period is found at the first wrap, see the module
        docstring), or a known period in angle LSB (e.g. 36000 for 360 deg): then every
        step is taken modulo it and the rate is not used.
    periods
        The candidate periods in automatic mode [LSB].

    """

    def __init__(self, fixed_period_lsb: Optional[int] = None,
                 periods: Sequence[int] = CANDIDATE_PERIODS_LSB) -> None:
        if fixed_period_lsb is not None and not (
                isinstance(fixed_period_lsb, int) and fixed_period_lsb >= 2):
            raise ValueError(f'fixed_period_lsb must be an int >= 2, got {fixed_period_lsb!r}')
        if not periods or any(not isinstance(p, int) or p < 2 for p in periods):
            raise ValueError(f'periods must be ints >= 2, got {periods!r}')
        self._fixed = fixed_period_lsb
        self._periods = tuple(periods)
        self._period: Optional[int] = fixed_period_lsb
        self._last: Optional[Tuple[int, int, int]] = None  # angle, rate, stamp
        self._value_lsb = 0.0
        #: Wraps resolved (whole periods removed), and jumps refused.
        self.wraps = 0
        self.unexplained_jumps = 0
        self.last_jump: Optional[Jump] = None

    @property
    def automatic(self) -> bool:
        """Return whether the period is found from the data (no fixed period given)."""
        return self._fixed is None

    @property
    def period_deg(self) -> Optional[float]:
        """Return the wrap period in use [deg]; ``None`` while not yet detected."""
        return None if self._period is None else self._period * ANGLE_LSB_DEG

    @property
    def value_rad(self) -> float:
        """Return the last continuous angle [rad]; 0 before any sample."""
        return self._value_lsb * ANGLE_LSB_RAD

    def reset(self) -> None:
        """Restart from the next sample (after a device reset); the period is kept."""
        self._last = None
        self._value_lsb = 0.0

    def update(self, angle_raw: int, rate_raw: int, stamp_ns: int) -> float:
        """
        Feed one packet's angle and rate words and its stamp; return the angle [rad].

        The returned angle is continuous (device sign convention).
        """
        last = self._last
        self._last = (angle_raw, rate_raw, stamp_ns)
        if last is None:
            self._value_lsb = float(angle_raw)
            return self.value_rad
        step = angle_raw - last[0]
        if self._fixed is not None:
            half = self._fixed // 2
            self._value_lsb += (step + half) % self._fixed - half
        elif abs(step) <= JUMP_THRESHOLD_DEG * _LSB_PER_DEG:
            self._value_lsb += step
        else:
            self._value_lsb += self._resolve(step, last[1], rate_raw,
                                             max(0, stamp_ns - last[2]), stamp_ns)
        return self.value_rad

    def _resolve(self, step: int, rate0: int, rate1: int, dt_ns: int, stamp_ns: int
                 ) -> float:
        """Return the real step for a jump, from the rate; a refused jump is counted."""
        dt_s = dt_ns / _NS
        # rate LSB (0.01 deg/s) times seconds is angle LSB (0.01 deg)
        expected = 0.5 * (rate0 + rate1) * dt_s
        periods = self._periods if self._period is None else (self._period,)
        ks = {}
        for p in periods:
            k = int(round((step - expected) / p))
            for kk in (k - 1, k, k + 1):
                ks[(p, kk)] = abs(step - kk * p - expected)
        max_k = max(abs(k) for _, k in ks) + 1
        tolerance = min(TOLERANCE_DEG * _LSB_PER_DEG + TOLERANCE_FRACTION * abs(expected),
                        TOLERANCE_MAX_FRACTION_OF_GAP * _min_gap_lsb(periods, max_k))
        agree = {step - k * p: (p, k) for (p, k), err in ks.items() if err <= tolerance}
        if len(agree) == 1:
            real, (p, k) = next(iter(agree.items()))
            if k != 0:
                self.wraps += abs(k)
                if self._period is None:
                    self._period = p
            return float(real)
        self.unexplained_jumps += 1
        self.last_jump = Jump(stamp_ns, step * ANGLE_LSB_DEG, expected * ANGLE_LSB_DEG, dt_s)
        return expected
