"""
navkf_setup spin and umbmark from recorded runs (--bag): no robot, the floor typed in.

The simulator drives the tests by the odometry as the live commands do (a spin in place,
a UMBmark square each way: :class:`~navkf_ros.core.calibration.motion.MotionScript` on
the params' 0.15 m wheel separation) and the bags are written as a robot would record
them. The simulated robot's true geometry is its error model's (wheelbase 1.01 x 0.16 m,
mean radius 0.998 x nominal, E_d 1.003): calibrating from the bags must find it, and the floor
measurements (the simulator's truth) come in on stdin as a user types them.
"""

import io
import math

from bag_helpers import messages, simulated_drive, write_bag
from navkf_ros.core.calibration.motion import MotionLimits, MotionScript, spin_path, square_path
from navkf_ros.core.kinematics import angle_diff
from navkf_ros.sim.simulator import OdometryErrorModel
from navkf_ros.tools.calibration_cli.cli import main
import pytest
import yaml

RADIUS, NOMINAL, PARAMS_SEPARATION = 0.033, 0.16, 0.15
TRUE = OdometryErrorModel()
#: What both recover: the wheelbase over the mean radius (a turn by the wheels sees
#: only their ratio), in metres of the nominal radius.
SEPARATION = NOMINAL * TRUE.e_b / TRUE.radius_scale
PARAMS = f'/**:\n  ros__parameters:\n    wheel_separation: {PARAMS_SEPARATION}\n'


@pytest.fixture(scope='module')
def store():
    """Give the Jazzy type store of rosbags."""
    from rosbags.typesys import get_typestore, Stores
    return get_typestore(Stores.ROS2_JAZZY)


def _scripted(segments, limits, still_s=2.0):
    """Return a drive's wheel callback: stand ``still_s``, then the script by odometry."""
    script = MotionScript(segments, RADIUS, PARAMS_SEPARATION, limits)

    def wheels(t_s, left, right):
        if t_s < still_s:
            return 0.0, 0.0
        return script.step(t_s, left, right)
    return wheels


def _true_turn(drive):
    yaws = [p[3] for p in drive.truth]
    return sum(angle_diff(b, a) for a, b in zip(yaws, yaws[1:]))


def _setup(argv, tmp_path, monkeypatch, capsys, typed=''):
    params = tmp_path / 'robot.yaml'
    params.write_text(PARAMS)
    monkeypatch.setattr('sys.stdin', io.StringIO(typed))   # what the user types
    code = main([str(a) for a in argv] + ['--params', str(params), '--overlay',
                                          str(tmp_path / 'calibration.yaml')])
    return code, capsys.readouterr()


def _written(tmp_path):
    return yaml.safe_load((tmp_path / 'calibration.yaml').read_text())


@pytest.mark.parametrize('storage', ['mcap', 'rosbag1'])
def test_spin_from_a_bag_finds_the_wheel_separation(tmp_path, store, storage, monkeypatch,
                                                    capsys):
    """Two turns by the odometry, recorded; the mark typed in: the true wheelbase back."""
    drive = simulated_drive(25.0, seed=4, wheels=_scripted(
        spin_path(2.0), MotionLimits(yaw_rate_rad_s=0.8)))
    true = _true_turn(drive)
    past_deg = math.degrees(true - 2 * math.pi * round(true / (2 * math.pi)))
    path = tmp_path / ('spin.bag' if storage == 'rosbag1' else 'spin')
    bag = write_bag(path, messages(store, drive, truth=False), storage)
    code, out = _setup(['spin', '--bag', bag], tmp_path, monkeypatch, capsys,
                       f'{past_deg:.2f}\n')
    assert code == 0, out.err
    assert 'standing still before the spin' in out.out
    separation = _written(tmp_path)['/**']['ros__parameters']['wheel_separation']
    assert abs(separation / SEPARATION - 1.0) < 0.002, out.out
    assert abs(_written(tmp_path)['gyro_driver']['ros__parameters']['scale'] - 1.0) < 0.01


def test_umbmark_from_bags_with_the_ends_typed_in(tmp_path, store, monkeypatch, capsys):
    """A 1 m square each way, recorded (ccw first); the ends typed: E_b found."""
    bags, typed = [], ''
    for n, clockwise in enumerate((False, True)):
        drive = simulated_drive(40.0, seed=6 + n, wheels=_scripted(
            square_path(1.0, clockwise), MotionLimits(speed_m_s=0.2)))
        bags += ['--bag', write_bag(tmp_path / f'sq{n}', messages(store, drive, truth=False))]
        _, x, y, _ = drive.truth[-1]   # the start is the origin, heading +x
        typed += f'{x:.4f} {y:.4f}\n'
    code, out = _setup(['umbmark', '--side', '1.0', *bags], tmp_path, monkeypatch, capsys,
                       typed)
    assert code == 0, out.err
    assert '(cw): end error [m]: cw' in out.out and '(ccw): end error [m]: ccw' in out.out
    written = _written(tmp_path)['/**']['ros__parameters']
    assert abs(written['wheel_separation'] / SEPARATION - 1.0) < 0.002, out.out
    ratio = written['right_wheel_radius_multiplier'] / written['left_wheel_radius_multiplier']
    assert abs(ratio / TRUE.e_d - 1.0) < 0.002, out.out


def test_a_bag_without_motion_is_a_clear_error(tmp_path, store, monkeypatch, capsys):
    """A bag of the robot standing: exit 2 and why, nothing written."""
    drive = simulated_drive(3.0, motion=lambda t: (0.0, 0.0))
    bag = write_bag(tmp_path / 'still', messages(store, drive, truth=False))
    code, out = _setup(['umbmark', '--bag', bag], tmp_path, monkeypatch, capsys, '0 0\n')
    assert code == 2 and 'the wheels never turned' in out.err
    assert not (tmp_path / 'calibration.yaml').exists()
