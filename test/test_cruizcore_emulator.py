"""CruizCore emulator: error model, measurement, byte stream, commands, faults."""

import math
import random
import statistics

from navkf_ros.devices.cruizcore import (
    build_command, build_config, build_reset, CruizCoreParser, PACKET_SIZE)
from navkf_ros.sim.cruizcore_emulator import CruizCoreEmulator
from navkf_ros.sim.gyro_model import GyroErrorModel, GyroSensorModel
import pytest

DEG = math.pi / 180.0
DEG_PER_H = DEG / 3600.0


def _run(emu, duration_s, rate_rad_s=0.0, dt_s=0.004, t0_s=0.0):
    """Step the emulator over ``duration_s``; return the raw bytes."""
    out = bytearray()
    n = int(round(duration_s / dt_s))
    for k in range(n + 1):
        out += emu.step(t0_s + k * dt_s, rate_rad_s)
    return bytes(out)


def _parse(data):
    parser = CruizCoreParser()
    return parser.feed(data), parser


def test_default_error_model_follows_spec_table():
    e = GyroErrorModel()
    assert 0.0 < e.bias_rad_s <= 10 * DEG_PER_H
    # Bias random walk: about 10 deg/h (one sigma) after one hour.
    assert e.bias_drift_rad_s_per_sqrt_s * math.sqrt(3600.0) == pytest.approx(10 * DEG_PER_H)
    assert 0.0 < e.rate_noise_std_rad_s < 0.1 * DEG
    assert e.scale_factor_error == pytest.approx(0.005)


def test_error_model_mapping_and_validation():
    e = GyroErrorModel.from_mapping({'scale_factor_error': 0.01, 'bias_rad_s': 1})
    assert e.scale_factor_error == 0.01 and e.bias_rad_s == 1.0
    assert GyroErrorModel.from_mapping(e.as_dict()) == e
    with pytest.raises(ValueError, match='unknown'):
        GyroErrorModel.from_mapping({'bias': 0.1})
    with pytest.raises(ValueError):
        GyroErrorModel(rate_noise_std_rad_s=-1.0)
    with pytest.raises(ValueError):
        GyroErrorModel(bias_rad_s=math.nan)
    with pytest.raises(ValueError):
        GyroErrorModel.from_mapping({'bias_rad_s': 'x'})


def test_ideal_sensor_is_quantised_clockwise_positive_and_wraps():
    sensor = GyroSensorModel(GyroErrorModel.ideal())
    rate = 90.0 * DEG  # counter-clockwise, REP 103
    readings = [sensor.sample(0.01, rate) for _ in range(300)]  # 3 s: 270 deg
    assert all(r.rate_raw == -9000 for r in readings)
    assert readings[0].rate_rad_s == pytest.approx(-rate)
    # 0.9 deg per sample, clockwise positive: -0.9, -1.8, ...
    assert readings[0].angle_raw == -90
    assert readings[99].angle_raw == -9000
    # After 270 deg counter-clockwise the device angle reads -270 wrapped = +90 deg.
    assert readings[-1].angle_raw == 9000
    assert all(-18000 <= r.angle_raw < 18000 for r in readings)
    assert readings[-1].angle_rad == pytest.approx(math.pi / 2)


def test_rate_quantisation_is_0_01_deg_s():
    sensor = GyroSensorModel(GyroErrorModel.ideal())
    assert sensor.sample(0.01, -0.004 * DEG).rate_raw == 0
    assert sensor.sample(0.01, -0.016 * DEG).rate_raw == 2


def test_scale_factor_and_bias_enter_rate_and_angle():
    e = GyroErrorModel(bias_rad_s=0.5 * DEG, bias_drift_rad_s_per_sqrt_s=0.0,
                       rate_noise_std_rad_s=0.0, scale_factor_error=0.005)
    sensor = GyroSensorModel(e)
    r = None
    for _ in range(100):
        r = sensor.sample(0.01, 10.0 * DEG)
    # (1.005 * 10 + 0.5) deg/s, clockwise positive.
    assert r.rate_raw == -1055
    assert r.angle_raw == -1055


def test_bias_drift_is_about_10_deg_per_hour_over_an_hour():
    e = GyroErrorModel(bias_rad_s=0.0, rate_noise_std_rad_s=0.0)
    changes = []
    for seed in range(2000):
        s = GyroSensorModel(e, seed=seed)
        s.sample(3600.0, 0.0)
        changes.append(s.bias_rad_s)
    assert statistics.pstdev(changes) == pytest.approx(10 * DEG_PER_H, rel=0.1)


def test_rate_noise_std_matches_model():
    e = GyroErrorModel(bias_rad_s=0.0, bias_drift_rad_s_per_sqrt_s=0.0, scale_factor_error=0.0)
    sensor = GyroSensorModel(e, seed=3)
    rates = [sensor.sample(0.01, 0.0).rate_rad_s for _ in range(20000)]
    assert abs(statistics.fmean(rates)) < 0.002 * DEG
    assert statistics.pstdev(rates) == pytest.approx(e.rate_noise_std_rad_s, rel=0.05)


def test_seed_makes_runs_repeatable():
    def stream(seed):
        return _run(CruizCoreEmulator(seed=seed), 1.0, 0.3)
    assert stream(7) == stream(7)
    assert stream(7) != stream(8)


def test_emulator_stream_is_byte_exact_100_hz():
    emu = CruizCoreEmulator(GyroErrorModel.ideal())
    data = _run(emu, 1.0, -12.34 * DEG)  # clockwise 12.34 deg/s: device +12.34
    assert len(data) == 101 * PACKET_SIZE  # t = 0, 0.01, ..., 1.00
    readings, parser = _parse(data)
    assert parser.checksum_failures == 0 and parser.bytes_skipped == 0
    assert {r.rate_raw for r in readings} == {1234}
    assert readings[-1].angle_raw == 1246  # 101 samples of 0.1234 deg
    assert data[:2] == b'\xff\xff'


def test_step_does_not_emit_twice_and_ignores_time_going_back():
    emu = CruizCoreEmulator(GyroErrorModel.ideal())
    assert len(emu.step(0.0, 0.0)) == 8
    assert emu.step(0.0, 0.0) == b''
    assert emu.step(0.005, 0.0) == b''
    assert len(emu.step(0.0301, 0.0)) == 3 * 8
    assert emu.step(0.01, 0.0) == b''


def test_reset_zeroes_angle_and_pauses_output():
    emu = CruizCoreEmulator(GyroErrorModel.ideal(), reset_pause_s=0.5)
    before, _ = _parse(_run(emu, 1.0, 30.0 * DEG))
    assert before[-1].angle_raw == -3030
    emu.feed(build_reset(), 1.0)
    assert emu.resets == 1 and emu.commands[-1] == (1.0, 'MIB,RESET')
    paused = _run(emu, 0.49, 0.0, t0_s=1.004)
    assert paused == b''
    after, _ = _parse(_run(emu, 0.5, 0.0, t0_s=1.5))
    assert len(after) >= 49
    assert all(r.angle_raw == 0 for r in after)


def test_mia_changes_rate_and_bad_checksum_is_ignored():
    emu = CruizCoreEmulator(GyroErrorModel.ideal())
    _run(emu, 0.2)
    bad = bytearray(build_config(rate_hz=25))
    bad[-2:-1] = b'0' if bad[-2:-1] != b'0' else b'1'  # break the checksum digit
    emu.feed(bytes(bad), 0.2)
    assert emu.rate_hz == 100 and emu.commands_rejected == 1
    emu.feed(build_config(rate_hz=25, baud=19200), 0.2)
    assert emu.rate_hz == 25 and emu.baud == 19200
    packets, _ = _parse(_run(emu, 2.0, t0_s=0.204))
    assert len(packets) in (50, 51)
    emu.feed(build_command('MIA,,,,R,10,,,'), 2.3)  # unsupported rate: ignored
    assert emu.rate_hz == 25


def test_output_off_command_does_not_stop_the_stream():
    emu = CruizCoreEmulator(GyroErrorModel.ideal())
    _run(emu, 0.1)
    emu.feed(build_command('MIA,I,B,115200,R,100,D,N,N'), 0.1)
    assert len(_run(emu, 0.1, t0_s=0.104)) > 0


def test_corrupted_bytes_are_counted_by_the_parser():
    emu = CruizCoreEmulator(GyroErrorModel.ideal(), corrupt_rate=0.01, seed=1)
    readings, parser = _parse(_run(emu, 10.0, 0.2))
    sent = emu.packets_sent
    assert sent == 1001
    assert parser.checksum_failures > 0
    # About 8 % of packets carry a corrupted byte (1 - 0.99 ** 8); the rest come through.
    assert 0.04 * sent < emu.packets_hit < 0.12 * sent
    assert len(readings) == sent - emu.packets_hit


def test_dropped_bytes_and_silence():
    emu = CruizCoreEmulator(GyroErrorModel.ideal(), drop_rate=0.01, seed=2)
    data = _run(emu, 5.0)
    assert len(data) < emu.packets_sent * PACKET_SIZE
    readings, parser = _parse(data)
    assert 0.8 * emu.packets_sent <= len(readings) < emu.packets_sent
    emu.drop_rate = 0.0
    emu.silent = True
    assert _run(emu, 1.0, t0_s=5.004) == b''
    emu.silent = False
    assert len(_run(emu, 0.1, t0_s=6.004)) > 0
    with pytest.raises(ValueError):
        emu.corrupt_rate = 1.5


def test_faults_do_not_change_the_sensor_sequence():
    clean = CruizCoreEmulator(seed=5)
    faulty = CruizCoreEmulator(seed=5, corrupt_rate=0.05)
    _run(clean, 1.0, 0.1)
    _run(faulty, 1.0, 0.1)
    assert clean.last_reading == faulty.last_reading


def test_constructor_validation():
    with pytest.raises(ValueError):
        CruizCoreEmulator(rate_hz=200)
    with pytest.raises(ValueError):
        CruizCoreEmulator(drop_rate=-0.1)
    with pytest.raises(ValueError):
        GyroSensorModel(wrap_mode='pm400')
    with pytest.raises(ValueError):
        GyroSensorModel().sample(0.0, 0.0)


def _uneven_calls(seed=3, duration_s=20.0):
    """Call times 1-60 ms apart (a loaded device loop) and a turning, rippling heading."""
    rng = random.Random(seed)
    t, times = 0.0, []
    while t < duration_s:
        times.append(t)
        t += rng.uniform(0.001, 0.06)

    def yaw(t_s):   # 0.4 rad/s turn plus a PID-frame ripple (30.3 Hz) of 0.05 rad/s
        return 0.4 * t_s + 0.05 / (2 * math.pi * 30.3) * math.sin(2 * math.pi * 30.3 * t_s)
    return times, yaw


def _turns_of(readings):
    """Return the device's unwrapped turn [rad] at each sample after the first, REP 103."""
    period = 655.36 * DEG   # the int16 wrap: the emulator runs in that mode below
    total, turns = 0.0, []
    for before, after in zip(readings, readings[1:]):
        total += math.remainder(after.angle_rad - before.angle_rad, period)
        turns.append(-(total + readings[0].angle_rad))
    return turns


def test_step_to_yaw_integrates_the_true_heading_however_uneven_the_calls():
    """The device angle follows the true heading; one rate per call walks off it."""
    times, yaw = _uneven_calls()
    by_yaw, by_rate = (CruizCoreEmulator(GyroErrorModel.ideal(), wrap_mode='int16')
                       for _ in range(2))
    data_yaw, data_rate = bytearray(), bytearray()
    for t0, t1 in zip(times, times[1:]):
        data_yaw += by_yaw.step_to_yaw(t1, yaw(t1))
        data_rate += by_rate.step(t1, (yaw(t1) - yaw(t0)) / (t1 - t0))
    errors = {}
    for name, data in (('yaw', data_yaw), ('rate', data_rate)):
        readings, _ = _parse(bytes(data))
        assert len(readings) > 1900
        sample_s = [times[1] + (k + 1) * 0.01 for k in range(len(readings) - 1)]
        errors[name] = max(abs(turn - (yaw(t_s) - yaw(times[1])))
                           for turn, t_s in zip(_turns_of(readings), sample_s))
    # the ripple between two calls (linear there) and the 0.01 deg quantisation only
    assert errors['yaw'] < 0.05 * DEG, errors
    # the old way: a sample charged with its call's mean rate over a whole period
    assert errors['rate'] > 0.2 * DEG, errors
