"""
navkf_setup spin and umbmark from recorded runs (--bag): no robot, the floor typed in.

The simulator drives the tests (a spin in place, squares both ways) with its true wheel
separation 0.16 m and the bags are written as a robot would record them; the params say
0.15 m. Calibrating from the bags must find the true separation, as the live commands do,
and the floor measurements come in on stdin as a user types them.
"""

import io
import math

from bag_helpers import messages, simulated_drive, write_bag
from navkf_ros.core.kinematics import angle_diff
from navkf_ros.tools.calibration_cli.cli import main
import pytest
import yaml

TRUE_SEPARATION = 0.16
PARAMS = '/**:\n  ros__parameters:\n    wheel_separation: 0.15\n'


@pytest.fixture(scope='module')
def store():
    """Give the Jazzy type store of rosbags."""
    from rosbags.typesys import get_typestore, Stores
    return get_typestore(Stores.ROS2_JAZZY)


def _true_turn(drive):
    yaws = [p[3] for p in drive.truth]
    return sum(angle_diff(b, a) for a, b in zip(yaws, yaws[1:]))


def _square(clockwise, side=1.0, v=0.2, w=1.0):
    edge, corner = side / v, 0.5 * math.pi / w
    sign = -1.0 if clockwise else 1.0

    def motion(t):
        t -= 2.0   # standing still first
        if t < 0.0 or t >= 4 * (edge + corner):
            return 0.0, 0.0
        return (v, 0.0) if t % (edge + corner) < edge else (0.0, sign * w)
    return motion, 2.0 + 4 * (edge + corner) + 1.0


def _setup(argv, tmp_path, monkeypatch, capsys, typed=''):
    params = tmp_path / 'robot.yaml'
    params.write_text(PARAMS)
    monkeypatch.setattr('sys.stdin', io.StringIO(typed))
    code = main([str(a) for a in argv] + ['--params', str(params), '--overlay',
                                          str(tmp_path / 'calibration.yaml')])
    return code, capsys.readouterr()


@pytest.mark.parametrize('storage', ['mcap', 'rosbag1'])
def test_spin_from_a_bag_finds_the_wheel_separation(tmp_path, store, storage, monkeypatch,
                                                    capsys):
    """Two turns recorded; the mark read off the floor: wheel_separation 0.16 m back."""
    drive = simulated_drive(2.0 + 4 * math.pi / 0.8 + 1.0, seed=4,
                            motion=lambda t: (0.0, 0.8) if 2.0 <= t < 2.0 + 4 * math.pi / 0.8
                            else (0.0, 0.0))
    true = _true_turn(drive)
    past_deg = math.degrees(true - 2 * math.pi * round(true / (2 * math.pi)))
    path = tmp_path / ('spin.bag' if storage == 'rosbag1' else 'spin')
    bag = write_bag(path, messages(store, drive, truth=False), storage)
    code, out = _setup(['spin', '--bag', bag, '--past-mark-deg', f'{past_deg:.3f}'],
                       tmp_path, monkeypatch, capsys)
    assert code == 0, out.err
    assert 'standing still before the spin' in out.out
    written = yaml.safe_load((tmp_path / 'calibration.yaml').read_text())
    separation = written['/**']['ros__parameters']['wheel_separation']
    assert abs(separation - TRUE_SEPARATION) < 0.002, out.out
    assert abs(written['gyro_driver']['ros__parameters']['scale'] - 1.0) < 0.01


def test_umbmark_from_bags_with_the_ends_typed_in(tmp_path, store, monkeypatch, capsys):
    """A square each way, recorded; the end positions typed: E_b gives 0.16 m."""
    bags, typed = [], ''
    for n, clockwise in enumerate((True, False)):
        motion, seconds = _square(clockwise)
        drive = simulated_drive(seconds, seed=6 + n, motion=motion)
        bags += ['--bag', write_bag(tmp_path / f'sq{n}', messages(store, drive, truth=False))]
        _, x, y, _ = drive.truth[-1]
        typed += f'{x:.4f} {y:.4f}\n'
    code, out = _setup(['umbmark', '--side', '1.0', *bags], tmp_path, monkeypatch, capsys,
                       typed)
    assert code == 0, out.err
    assert '(cw): end error [m]: cw' in out.out and '(ccw): end error [m]: ccw' in out.out
    written = yaml.safe_load((tmp_path / 'calibration.yaml').read_text())
    separation = written['/**']['ros__parameters']['wheel_separation']
    assert abs(separation - TRUE_SEPARATION) < 0.004, out.out


def test_a_bag_without_motion_is_a_clear_error(tmp_path, store, monkeypatch, capsys):
    """A bag of the robot standing: exit 2 and why, nothing written."""
    drive = simulated_drive(3.0, motion=lambda t: (0.0, 0.0))
    bag = write_bag(tmp_path / 'still', messages(store, drive, truth=False))
    code, out = _setup(['umbmark', '--bag', bag], tmp_path, monkeypatch, capsys, '0 0\n')
    assert code == 2 and 'the wheels never turned' in out.err
    assert not (tmp_path / 'calibration.yaml').exists()
