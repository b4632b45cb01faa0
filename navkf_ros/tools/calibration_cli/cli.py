"""
navkf_setup: the bring-up self-test and the guided calibrations, over the nodes' topics.

    navkf_setup {selftest,spin,umbmark,gyro} [options] [--ros-args ...]

Works the same on the robot and on fake_hardware (``--oracle`` answers the floor
measurements from its ground truth). Every command prints the limits it moves within
first (``--yes`` skips the question), stops the wheels on Ctrl-C, prints its findings and
the exact parameter values to change, and merges them into ``--overlay``
(``calibration.yaml``). Exit status: 0 done (selftest: nothing wrong), 1 findings, 2 bad
usage or a robot that does not answer, 3 declined, 130 Ctrl-C. ``spin`` and ``umbmark``
also take recorded runs (``--bag``, :mod:`navkf_ros.tools.calibration_cli.from_bag`):
no robot is asked then. doc/calibration.md is the manual.
"""

from __future__ import annotations

import argparse
import math
import sys
from typing import List, Optional

from navkf_ros.core.params_file import ParamsFileError
from navkf_ros.tools.bag_io import BagError
from navkf_ros.tools.calibration_cli.client import SetupClient, SetupError
from navkf_ros.tools.calibration_cli.commands import COMMANDS, EXIT_USAGE, live_robot, load_robot
from navkf_ros.tools.ros_client import run_client, with_namespace
from rclpy.signals import SignalHandlerOptions


def _positive(text: str) -> float:
    value = float(text)
    if not (math.isfinite(value) and value > 0.0):
        raise argparse.ArgumentTypeError(f'must be a positive number, got {text!r}')
    return value


def build_parser() -> argparse.ArgumentParser:
    """Build the command-line parser."""
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument('--params', action='append', default=[], metavar='FILE',
                        help='params file(s) the nodes run with, in order (robot.yaml); '
                             'the overlay is read after them')
    common.add_argument('--overlay', default='calibration.yaml',
                        help='the overlay to merge the results into (default '
                             'calibration.yaml)')
    common.add_argument('--no-write', action='store_true',
                        help='print the parameter changes, do not write the overlay')
    common.add_argument('--yes', action='store_true',
                        help='do not ask before moving the robot')
    common.add_argument('--oracle', nargs='?', const='fake_hardware', default=None,
                        metavar='NODE', help="answer the floor measurements by NODE's "
                        'floor_mark/floor_measure services (fake_hardware)')
    common.add_argument('--control-rate', type=_positive, default=30.0,
                        help='wheel command rate [Hz] (default 30)')
    common.add_argument('--namespace', default='',
                        help="the robot's namespace (its bring-up's --namespace; the same as "
                             '--ros-args -r __ns:=/NAME)')
    common.add_argument('--connect-timeout', type=_positive, default=15.0,
                        help='wait this long for the nodes [s] (default 15)')
    parser = argparse.ArgumentParser(
        prog='navkf_setup', description='Self-test and calibrate a differential-drive '
        'robot through the running nodes.')
    sub = parser.add_subparsers(dest='command', required=True)
    p = sub.add_parser('selftest', parents=[common], help='find wiring mistakes')
    p.add_argument('--rest', type=_positive, default=5.0, help='stand still [s] (5)')
    p.add_argument('--wheel-speed', type=_positive, default=3.0,
                   help='wheel speed of the one-wheel trials and the turn [rad/s] (3)')
    p.add_argument('--step-speed', type=_positive, default=6.0,
                   help='speed step [rad/s] (6)')
    p.add_argument('--ladder-max', type=int, default=6,
                   help='try 1..N counts per PID frame from rest (6)')
    p = sub.add_parser('spin', parents=[common], help='wheelbase and gyro scale')
    p.add_argument('--turns', type=float, default=10.0,
                   help='turns in place (negative: clockwise) (10)')
    p.add_argument('--yaw-rate', type=_positive, default=0.8, help='[rad/s] (0.8)')
    p.add_argument('--still', type=_positive, default=5.0,
                   help='stand still first for the gyro bias [s] (5)')
    p.add_argument('--bag', action='append', default=[], metavar='BAG',
                   help='calibrate from a recorded spin instead of the robot (the mark '
                        'still typed in, or --past-mark-deg)')
    p.add_argument('--past-mark-deg', type=float, default=None,
                   help='the angle past the floor mark, instead of the prompt [deg]')
    p = sub.add_parser('umbmark', parents=[common], help="Borenstein's UMBmark")
    p.add_argument('--bag', action='append', default=[], metavar='BAG',
                   help='a recorded square run (repeat: one bag a run, either direction) '
                        'instead of driving; the end positions still typed in'),
    p.add_argument('--side', type=_positive, default=4.0, help='square side [m] (4)')
    p.add_argument('--runs', type=int, default=5, help='runs per direction (5)')
    p.add_argument('--speed', type=_positive, default=0.1, help='[m/s] (0.1)')
    p.add_argument('--ends', metavar='FILE', default=None,
                   help='do not drive: read "cw|ccw X Y" end errors [m] from FILE '
                        "(no ROS: the wheelbase is the params files' and the overlay's)")
    p = sub.add_parser('gyro', parents=[common], help='gyro bias, noise, Allan, scale')
    p.add_argument('--still', type=_positive, default=300.0,
                   help='stand still [s] (300; 1 deg/h needs about 1200)')
    p.add_argument('--plot', default='allan.png', help='Allan plot PNG ("" for none)')
    p.add_argument('--turns', type=float, default=0.0,
                   help='then this many turns against a floor mark for the scale (0: none)')
    p.add_argument('--yaw-rate', type=_positive, default=0.8, help='[rad/s] (0.8)')
    p.add_argument('--past-mark-deg', type=float, default=None,
                   help='the angle past the floor mark, instead of the prompt [deg]')
    return parser


def main(argv: Optional[List[str]] = None) -> int:
    """Entry point of ``navkf_setup``."""
    argv = sys.argv[1:] if argv is None else argv
    ros_part: List[str] = []
    if '--ros-args' in argv:
        ros_part = argv[argv.index('--ros-args'):]
        argv = argv[:argv.index('--ros-args')]
    args = build_parser().parse_args(argv)
    try:
        robot = load_robot(args.params, args.overlay)
    except (ParamsFileError, ValueError, TypeError) as exc:
        print(f'navkf_setup: {exc}', file=sys.stderr)
        return EXIT_USAGE
    command = COMMANDS[args.command]

    def out(text: str) -> None:
        print(text, flush=True)

    def body(client: SetupClient) -> int:
        try:
            return command(client, live_robot(robot, client, out), args, out, input)
        except (SetupError, ValueError) as exc:
            client.stop()
            print(f'navkf_setup {args.command}: {exc}', file=sys.stderr)
            return EXIT_USAGE
        except KeyboardInterrupt:
            client.stop()
            print(f'navkf_setup {args.command}: interrupted, wheels stopped', file=sys.stderr)
            raise

    if (args.command == 'umbmark' and args.ends) or getattr(args, 'bag', None):
        # Nothing moves and no node is asked: a robot need not be running (or near).
        try:
            return command(None, robot, args, out, input)
        except (SetupError, ValueError, BagError) as exc:
            print(f'navkf_setup {args.command}: {exc}', file=sys.stderr)
            return EXIT_USAGE

    # rclpy's own SIGINT handler shuts the context down, and the wheels could then not
    # be told to stop: Ctrl-C is a plain KeyboardInterrupt here (body stops the wheels).
    return run_client(with_namespace(['navkf_setup'] + ros_part, args.namespace),
                      lambda: SetupClient(robot.left_joint, robot.right_joint,
                                          args.oracle or 'fake_hardware'), body,
                      signal_handler_options=SignalHandlerOptions.NO)
