"""The driver's host-side processing (no ROS): sign, scale, unwrapping, stamps."""

import math

from navkf_ros.devices.cruizcore import encode_packet
from navkf_ros.devices.cruizcore_host import CruizCoreHost
from navkf_ros.sim.cruizcore_emulator import CruizCoreEmulator
from navkf_ros.sim.gyro_model import GyroErrorModel
import pytest

DEG = math.pi / 180.0
MS = 1_000_000


def _stream(rate_rad_s, seconds, dt_s=0.01):
    emu = CruizCoreEmulator(GyroErrorModel.ideal())
    return [emu.step(k * dt_s, rate_rad_s) for k in range(int(round(seconds / dt_s)) + 1)]


def test_invert_gives_rep103_sign_for_a_counter_clockwise_turn():
    host = CruizCoreHost(invert=True)
    samples = [s for k, chunk in enumerate(_stream(45 * DEG, 1.0))
               for s in host.process(chunk, k * 10 * MS)]
    assert samples[0].reading.rate_raw == -4500  # device: clockwise positive
    assert all(s.rate_rad_s == pytest.approx(45 * DEG) for s in samples)
    assert samples[-1].yaw_rad == pytest.approx(101 * 0.45 * DEG)


def test_no_invert_keeps_device_sign_and_scale_applies():
    host = CruizCoreHost(invert=False, scale=1.01)
    samples = host.process(b''.join(_stream(45 * DEG, 0.1)), 0)
    assert samples[0].rate_rad_s == pytest.approx(-45 * DEG * 1.01)
    assert samples[-1].yaw_rad == pytest.approx(-11 * 0.45 * DEG * 1.01)


def test_yaw_is_continuous_across_the_device_wrap():
    host = CruizCoreHost()
    samples = []
    for k, chunk in enumerate(_stream(-120 * DEG, 10.0)):  # 1200 deg clockwise
        samples += host.process(chunk, k * 10 * MS)
    raw_angles = [s.reading.angle_raw for s in samples]
    assert max(raw_angles) <= 17999 and min(raw_angles) >= -18000
    steps = [b.yaw_rad - a.yaw_rad for a, b in zip(samples, samples[1:])]
    assert all(step == pytest.approx(-1.2 * DEG, abs=1e-9) for step in steps)
    assert samples[-1].yaw_rad == pytest.approx(-1001 * 1.2 * DEG)


def test_other_wrap_period_is_unwrapped_too():
    # A unit that wraps like int16 (+/-327.68 deg): the angle runs past 180 deg.
    host = CruizCoreHost(angle_wrap_deg=327.68, invert=False)
    data = b''.join(encode_packet(0, a) for a in (32000, 32700, -32736, -32036))
    yaws = [s.yaw_rad / DEG for s in host.process(data, 0)]
    assert yaws == pytest.approx([320.0, 327.0, 328.0, 335.0])


def test_stamps_spread_back_from_arrival_and_strictly_increase():
    host = CruizCoreHost(rate_hz=100)
    pkt = encode_packet(0, 0)
    first = host.process(pkt * 3, 3000 * MS)
    assert [s.stamp_ns for s in first] == [2980 * MS, 2990 * MS, 3000 * MS]
    # A late read right after: never before the previous stamp.
    second = host.process(pkt * 3, 3001 * MS)
    stamps = [s.stamp_ns for s in first + second]
    assert all(b > a for a, b in zip(stamps, stamps[1:]))
    assert second[-1].stamp_ns >= 3001 * MS
    # A clock that jumped back by more than a second re-bases the stamps.
    assert host.process(pkt, 5 * MS)[0].stamp_ns == 5 * MS


def test_reset_yaw_restarts_from_the_next_angle_and_partial_packets_are_dropped():
    host = CruizCoreHost(invert=False)
    host.process(encode_packet(0, 9000), 0)
    host.reset_yaw()
    assert host.process(encode_packet(0, 100), MS)[0].yaw_rad == pytest.approx(1.0 * DEG)
    host.process(encode_packet(0, 200)[:5], 2 * MS)
    host.reset_link()
    assert host.process(encode_packet(0, 300)[5:], 3 * MS) == []
    assert host.process(encode_packet(0, 300), 4 * MS)[0].yaw_rad == pytest.approx(3.0 * DEG)


def test_host_rejects_bad_configuration():
    with pytest.raises(ValueError):
        CruizCoreHost(rate_hz=0)
    with pytest.raises(ValueError):
        CruizCoreHost(scale=-1.0)
