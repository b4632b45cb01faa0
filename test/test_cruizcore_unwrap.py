"""
Unwrapping the device angle without knowing its period (pure: emulator bytes, no ROS).

The emulator wraps its angle over +/-180 deg (``pm180``) or lets the int16 word overflow
(``int16``, +/-327.68 deg); the host, in its default automatic mode, must follow both
across several wraps in both directions, at every output rate, with noise on the rate,
jittered arrival stamps and packets lost around a wrap.
"""

import math
import random

from navkf_ros.devices.angle_unwrap import RateCheckedUnwrapper
from navkf_ros.devices.cruizcore import encode_packet
from navkf_ros.devices.cruizcore_host import CruizCoreHost
from navkf_ros.sim.cruizcore_emulator import CruizCoreEmulator
from navkf_ros.sim.gyro_model import GyroErrorModel, GyroSensorModel
import pytest

DEG = math.pi / 180.0
NS = 1_000_000_000
PERIODS = {'pm180': 360.0, 'int16': 655.36}


def _packets(wrap_mode, rate_hz, direction, seconds, noise_deg_s=0.5, seed=0):
    """Return ``[(t_s, packet bytes, true unwrapped angle [rad])]`` of a varying turn."""
    errors = GyroErrorModel(rate_noise_std_rad_s=noise_deg_s * DEG)
    emu = CruizCoreEmulator(errors, rate_hz=rate_hz, seed=seed, wrap_mode=wrap_mode)
    out = []
    for k in range(int(seconds * rate_hz) + 1):
        t = k / rate_hz
        rate = direction * (150.0 + 60.0 * math.sin(0.7 * t)) * DEG
        data = emu.step(t, rate)
        if data:
            out.append((t, data, emu.sensor.internal_angle_rad))
    return out


def _run(host, packets, jitter_ms=3.0, seed=1):
    """Feed each packet at its time plus a random delay; return (samples, truths)."""
    rnd = random.Random(seed)
    samples, truths = [], []
    for t, data, truth in packets:
        arrival = int((t + rnd.uniform(0.0, jitter_ms * 1e-3)) * NS)
        got = host.process(data, arrival)
        samples += got
        truths += [truth] * len(got)
    return samples, truths


def _wraps_in(samples):
    raws = [s.reading.angle_raw for s in samples]
    return sum(1 for a, b in zip(raws, raws[1:]) if abs(b - a) > 9000)


@pytest.mark.parametrize('wrap_mode', sorted(PERIODS))
@pytest.mark.parametrize('rate_hz', [25, 50, 100])
@pytest.mark.parametrize('direction', [1, -1])
def test_both_wrap_modes_several_wraps_both_directions_every_rate(wrap_mode, rate_hz,
                                                                  direction):
    packets = _packets(wrap_mode, rate_hz, direction, seconds=16.0, seed=rate_hz)
    host = CruizCoreHost(rate_hz=rate_hz)  # default: automatic
    samples, truths = _run(host, packets)
    assert _wraps_in(samples) >= 3  # the device angle really wrapped, several times
    errors = [abs(s.yaw_rad - truth) for s, truth in zip(samples, truths)]
    assert max(errors) < 0.02 * DEG  # the device's quantisation, nothing more
    unwrapper = host.unwrapper
    assert unwrapper.period_deg == pytest.approx(PERIODS[wrap_mode])
    assert unwrapper.wraps == _wraps_in(samples)
    assert unwrapper.unexplained_jumps == 0
    assert abs(samples[-1].yaw_rad) > 2000 * DEG


@pytest.mark.parametrize('wrap_mode', sorted(PERIODS))
@pytest.mark.parametrize('direction', [1, -1])
@pytest.mark.parametrize('rate_hz', [25, 50, 100])
@pytest.mark.parametrize('dropped', [(0,), (-1,), (-1, 0), (0, 1), (-2, -1, 0)])
def test_packets_lost_around_a_wrap_are_resolved_by_the_rate(
        wrap_mode, direction, rate_hz, dropped):
    packets = _packets(wrap_mode, rate_hz, direction, seconds=14.0, noise_deg_s=1.0, seed=7)
    raws = [int.from_bytes(data[4:6], 'little', signed=True) for _, data, _ in packets]
    wraps = [i for i in range(1, len(raws)) if abs(raws[i] - raws[i - 1]) > 9000]
    assert len(wraps) >= 3
    lost = {w + d for w in wraps for d in dropped}
    kept = [p for i, p in enumerate(packets) if i not in lost]
    host = CruizCoreHost(rate_hz=rate_hz)
    samples, truths = _run(host, kept, jitter_ms=5.0)
    errors = [abs(s.yaw_rad - truth) for s, truth in zip(samples, truths)]
    assert max(errors) < 0.02 * DEG
    assert host.unwrapper.period_deg == pytest.approx(PERIODS[wrap_mode])
    assert host.unwrapper.unexplained_jumps == 0


@pytest.mark.parametrize('wrap_mode', sorted(PERIODS))
def test_late_batched_reads_of_a_busy_host_do_not_confuse_it(wrap_mode):
    """Reads up to 150 ms late, several packets each (stamps spread back from the read)."""
    packets = _packets(wrap_mode, 100, -1, seconds=16.0, seed=11)
    rnd = random.Random(3)
    host = CruizCoreHost(rate_hz=100)
    samples, truths, pending = [], [], []
    next_read = 0.0
    for t, data, truth in packets:
        pending.append((data, truth))
        if t >= next_read:
            got = host.process(b''.join(d for d, _ in pending), int((t + 0.002) * NS))
            samples += got
            truths += [tr for _, tr in pending]
            pending = []
            next_read = t + rnd.uniform(0.0, 0.15)
    assert _wraps_in(samples) >= 3
    assert max(abs(s.yaw_rad - tr) for s, tr in zip(samples, truths)) < 0.02 * DEG
    assert host.unwrapper.unexplained_jumps == 0


def test_a_fixed_360_period_on_an_int16_device_jumps_64_deg_and_automatic_does_not():
    packets = _packets('int16', 100, 1, seconds=6.0, noise_deg_s=0.0)
    truth_end = packets[-1][2]
    fixed, _ = _run(CruizCoreHost(angle_wrap_deg=180.0), packets)
    auto, _ = _run(CruizCoreHost(), packets)
    assert _wraps_in(auto) >= 1
    # The old guess: each int16 wrap becomes a 720 - 655.36 = 64.64 deg error.
    jump_deg = (fixed[-1].yaw_rad - truth_end) / DEG
    assert jump_deg == pytest.approx(64.64 * _wraps_in(auto), abs=0.05)
    assert auto[-1].yaw_rad == pytest.approx(truth_end, abs=0.02 * DEG)


def test_fixed_period_override_unwraps_without_the_rate():
    host = CruizCoreHost(angle_wrap_deg=327.68, invert=False)
    # Rate words of zero: a rate check would refuse these jumps; the override does not ask.
    data = b''.join(encode_packet(0, a) for a in (32000, 32700, -32736, -32036))
    yaws = [s.yaw_rad / DEG for s in host.process(data, 0)]
    assert yaws == pytest.approx([320.0, 327.0, 328.0, 335.0])
    assert host.unwrapper.period_deg == pytest.approx(655.36)
    assert not host.unwrapper.automatic


def test_a_jump_no_period_explains_is_refused_and_the_yaw_follows_the_rate():
    unwrapper = RateCheckedUnwrapper()
    ms = 1_000_000
    # 10 deg/s clockwise (device sign), 10 ms apart: 0.1 deg per packet.
    assert unwrapper.update(0, 1000, 0) == 0.0
    unwrapper.update(10, 1000, 10 * ms)
    # Then the angle jumps by 200 deg: neither a 360 nor a 655.36 deg wrap.
    yaw = unwrapper.update(20010, 1000, 20 * ms)
    assert yaw == pytest.approx(0.2 * DEG)
    assert unwrapper.unexplained_jumps == 1
    jump = unwrapper.last_jump
    assert jump.step_deg == pytest.approx(200.0)
    assert jump.expected_deg == pytest.approx(0.1)
    assert jump.stamp_ns == 20 * ms
    # The next step is measured from the new angle: the yaw goes on from where it was.
    assert unwrapper.update(20020, 1000, 30 * ms) == pytest.approx(0.3 * DEG)
    assert unwrapper.period_deg is None  # nothing was detected from a refused jump
    # A -360 deg step the rate agrees with is a wrap: the period is now known.
    assert unwrapper.update(20030 - 36000, 1000, 40 * ms) == pytest.approx(0.4 * DEG)
    assert unwrapper.period_deg == pytest.approx(360.0)
    assert unwrapper.wraps == 1


def test_once_detected_only_that_period_is_accepted():
    unwrapper = RateCheckedUnwrapper()
    ms = 1_000_000
    unwrapper.update(17990, 1000, 0)
    unwrapper.update(17990 + 10 - 36000, 1000, 10 * ms)  # 179.9 -> -179.9: a 360 wrap
    assert unwrapper.period_deg == pytest.approx(360.0)
    # Now a step of +295.36 deg, which an int16 wrap would explain: not believed, because
    # the device cannot have both periods.
    unwrapper.update(-18000 + 20 + 65536 - 36000, 1000, 20 * ms)
    assert unwrapper.unexplained_jumps == 1
    assert unwrapper.value_rad == pytest.approx(180.1 * DEG)


def test_reset_restarts_from_the_next_angle_and_keeps_the_period():
    unwrapper = RateCheckedUnwrapper()
    unwrapper.update(17990, 1000, 0)
    unwrapper.update(17990 + 10 - 36000, 1000, 10_000_000)
    unwrapper.reset()
    assert unwrapper.update(500, 0, 20_000_000) == pytest.approx(5.0 * DEG)
    assert unwrapper.period_deg == pytest.approx(360.0)


def test_emulator_wrap_modes_and_bad_values():
    for mode, low, high in (('pm180', -18000, 17999), ('int16', -32768, 32767)):
        sensor = GyroSensorModel(GyroErrorModel.ideal(), wrap_mode=mode)
        raws = [sensor.sample(0.01, -200.0 * DEG).angle_raw for _ in range(800)]  # 1600 deg
        assert min(raws) >= low and max(raws) <= high
        assert min(raws) < low + 300 and max(raws) > high - 300
    with pytest.raises(ValueError):
        GyroSensorModel(wrap_mode='pm327')
    with pytest.raises(ValueError):
        RateCheckedUnwrapper(fixed_period_lsb=0)
    with pytest.raises(ValueError):
        CruizCoreHost(angle_wrap_deg=0.5)
