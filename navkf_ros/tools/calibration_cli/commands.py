"""
navkf_setup's four commands: each prints its limits, moves, asks, computes, writes.

Every command takes the robot's values in force (:class:`Robot`, from the params files
and the overlay), a :class:`~.client.SetupClient`, the parsed arguments and two
callables, ``out`` (print) and ``ask`` (input), so a floor measurement is a prompt, an
option, or fake_hardware's oracle (``--oracle``). It returns the exit status.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
import os
from typing import Any, Callable, Dict, List, Tuple

from navkf_ros.core.calibration import spin_test
from navkf_ros.core.calibration.gyro import (
    gyro_scale_from_turn, stamps_period_s, still_gyro)
from navkf_ros.core.calibration.motion import (
    MotionLimits, MotionScript, spin_path, square_path)
from navkf_ros.core.calibration.overlay import write_overlay
from navkf_ros.core.calibration.selftest import analyse, SelfTest, SelfTestLimits
from navkf_ros.core.calibration.umbmark import umbmark
from navkf_ros.core.calibration.wiring_findings import summary
from navkf_ros.core.kinematics import ticks_to_angle
from navkf_ros.core.params_file import load, read_parameters
from navkf_ros.devices.motor_board import FIRMWARE_MIN_COUNTS, ROSArduinoBridgeProtocol
from navkf_ros.tools.calibration_cli.from_bag import recorded_spin, recorded_square
from navkf_ros.tools.calibration_cli.report import (
    changes_text, findings_table, params_of, write_allan_plot)

EXIT_OK = 0
EXIT_FINDINGS = 1
EXIT_USAGE = 2
EXIT_DECLINED = 3
#: the wheelbase prior after a spin test or UMBmark (ekf_node's wheelbase_scale_std)
CALIBRATED_WHEELBASE_STD = 0.0005
#: the E_d prior after UMBmark (ekf_node's wheel_diameter_ratio_std)
CALIBRATED_DIAMETER_RATIO_STD = 0.0005

Out = Callable[[str], None]
Ask = Callable[[str], str]


@dataclass
class Robot:
    """The values in force: geometry, board, gyro (robot.yaml, then the overlay)."""

    wheel_radius_m: float = 0.033
    wheel_separation_m: float = 0.16
    ticks_per_rev: float = 1320.0
    pid_rate_hz: float = 30.0
    left_joint: str = 'left_wheel_joint'
    right_joint: str = 'right_wheel_joint'
    gyro_invert: bool = True
    gyro_scale: float = 1.0
    board_min_counts: int = FIRMWARE_MIN_COUNTS


def load_robot(params_files: List[str], overlay: str) -> Robot:
    """Read the values in force from the params files, then the overlay if it exists."""
    files = list(params_files) + ([overlay] if os.path.exists(overlay) else [])
    bridge = read_parameters(files, 'motor_bridge')
    gyro = read_parameters(files, 'gyro_driver')
    d = Robot()
    return Robot(float(bridge.get('wheel_radius', d.wheel_radius_m)),
                 float(bridge.get('wheel_separation', d.wheel_separation_m)),
                 float(bridge.get('ticks_per_rev', d.ticks_per_rev)),
                 float(bridge.get('pid_rate', d.pid_rate_hz)),
                 str(bridge.get('left_wheel_joint', d.left_joint)),
                 str(bridge.get('right_wheel_joint', d.right_joint)),
                 bool(gyro.get('invert', d.gyro_invert)), float(gyro.get('scale', 1.0)),
                 int(bridge.get('board_min_counts', d.board_min_counts)))


def live_robot(robot: Robot, client, out: Out) -> Robot:
    """Return ``robot`` with the values motor_bridge and gyro_driver really run with."""
    bridge = client.node_parameters('motor_bridge', [
        'wheel_radius', 'wheel_separation', 'ticks_per_rev', 'pid_rate', 'left_wheel_joint',
        'right_wheel_joint', 'board_min_counts'])
    gyro = client.node_parameters('gyro_driver', ['invert', 'scale'])
    if not bridge:
        out('motor_bridge does not answer get_parameters: using the params files')
    live = Robot(float(bridge.get('wheel_radius', robot.wheel_radius_m)),
                 float(bridge.get('wheel_separation', robot.wheel_separation_m)),
                 float(bridge.get('ticks_per_rev', robot.ticks_per_rev)),
                 float(bridge.get('pid_rate', robot.pid_rate_hz)),
                 str(bridge.get('left_wheel_joint', robot.left_joint)),
                 str(bridge.get('right_wheel_joint', robot.right_joint)),
                 bool(gyro.get('invert', robot.gyro_invert)),
                 float(gyro.get('scale', robot.gyro_scale)),
                 int(bridge.get('board_min_counts', robot.board_min_counts)))
    client.left_joint, client.right_joint = live.left_joint, live.right_joint
    return live


def confirm(limits: List[str], args, out: Out, ask: Ask) -> bool:
    """Print the limits; True if ``--yes`` or the user answers y."""
    out('navkf_setup will move the robot within these limits (Ctrl-C stops the wheels):')
    for line in limits:
        out(f'  {line}')
    if args.yes:
        return True
    return ask('Clear the floor around the robot. Go? [y/N] ').strip().lower() in ('y', 'yes')


def finish(update: Dict[str, Dict[str, Any]], args, out: Out, comment: str) -> None:
    """Print the parameter changes and merge them into the overlay."""
    current = load(args.overlay)
    out('Parameters to change:')
    out(changes_text(update, current))
    if update and not args.no_write:
        write_overlay(args.overlay, update, comment)
        out(f'written to {args.overlay} (pass it after robot.yaml: --params-file '
            f'robot.yaml --params-file {args.overlay})')


def _mark(client, args, out: Out, ask: Ask, what: str) -> None:
    if args.oracle:
        client.oracle_mark()
        out(f'{what}: marked (oracle)')
    else:
        ask(f'{what}, then press Enter ')


def _measure_turn(client, args, ask: Ask, turns: float) -> float:
    """Return the angle past the mark [deg], in the direction turned."""
    if args.past_mark_deg is not None:
        return args.past_mark_deg
    if args.oracle:
        return client.oracle_measure()[2] * math.copysign(1.0, turns)
    return _ask_float(ask, 'How many degrees past the floor mark is the robot (short of it: '
                      'negative)? ')


def _ask_float(ask: Ask, prompt: str, count: int = 1) -> Any:
    while True:
        text = ask(prompt).replace(',', ' ').split()
        try:
            values = [float(v) for v in text]
        except ValueError:
            values = []
        if len(values) == count and all(math.isfinite(v) for v in values):
            return values[0] if count == 1 else tuple(values)


def _still(client, seconds: float, out: Out):
    """Stand still for ``seconds``; return the StillGyro figures or None without a gyro."""
    out(f'standing still {seconds:.0f} s (gyro bias)...')
    client.take_gyro()
    client.stop()
    client.spin_for(seconds)
    samples = client.take_gyro()
    period = stamps_period_s([s[0] for s in samples])
    if period is None or len(samples) < 10:
        return None
    return still_gyro([s[2] for s in samples], period)


def run_selftest(client, robot: Robot, args, out: Out, ask: Ask) -> int:
    """``navkf_setup selftest``: wiring, gyro, encoders, the board's step and minimum."""
    limits = SelfTestLimits(rest_s=args.rest, wheel_speed_rad_s=args.wheel_speed,
                            step_speed_rad_s=args.step_speed)
    ladder = [ticks_to_angle(c, robot.ticks_per_rev) * robot.pid_rate_hz
              for c in range(1, args.ladder_max + 1)]
    test = SelfTest(limits, ladder)
    total = sum(p.duration_s + limits.settle_s for p in test.phases)
    top = limits.top_speed_rad_s
    if not confirm([f'wheel speed up to {top:.1f} rad/s ({top * robot.wheel_radius_m:.2f} '
                    'm/s), one wheel at a time, then a turn in place',
                    f'each wheel travels at most {top * limits.step_s * robot.wheel_radius_m:.2f}'
                    ' m per phase, forth and back',
                    f'about {total:.0f} s; a runaway wheel stops everything at once'],
                   args, out, ask):
        return EXIT_DECLINED
    client.wait_for_robot(args.connect_timeout, need_gyro=False)
    client.drive(test, args.control_rate, total + 60.0)
    # the counts motor_bridge really sends for a ladder command (its raise-or-zero rule)
    codec = ROSArduinoBridgeProtocol(robot.ticks_per_rev, robot.pid_rate_hz,
                                     robot.board_min_counts)
    findings = analyse(test, robot.wheel_radius_m, robot.wheel_separation_m,
                       robot.ticks_per_rev, robot.pid_rate_hz, robot.gyro_invert,
                       codec.wheel_speed_to_counts_per_frame, robot.board_min_counts)
    out(findings_table(findings))
    finish(params_of(findings), args, out, 'navkf_setup selftest')
    status = summary(findings)
    out('selftest: ' + ('nothing wrong' if status == EXIT_OK else 'FAULTS found (above)'))
    return status


def run_spin(client, robot: Robot, args, out: Out, ask: Ask) -> int:
    """``navkf_setup spin``: the wheelbase and the gyro's scale from N turns in place."""
    if getattr(args, 'bag', None):
        return _spin_from_bag(robot, args, out, ask)
    limits = MotionLimits(yaw_rate_rad_s=args.yaw_rate)
    wheel = args.yaw_rate * robot.wheel_separation_m / 2.0 / robot.wheel_radius_m
    seconds = abs(args.turns) * 2.0 * math.pi / args.yaw_rate + args.still
    if not confirm([f'{args.turns:g} turns in place at {math.degrees(args.yaw_rate):.0f} '
                    f'deg/s (wheels {wheel:.1f} rad/s), no travel',
                    f'about {seconds:.0f} s'], args, out, ask):
        return EXIT_DECLINED
    client.wait_for_robot(args.connect_timeout, need_gyro=False)
    still = _still(client, args.still, out)
    _mark(client, args, out, ask, "Mark the robot's heading on the floor")
    yaw0 = client.gyro_yaw
    script = MotionScript(spin_path(args.turns), robot.wheel_radius_m,
                          robot.wheel_separation_m, limits)
    duration = client.drive(script, args.control_rate, seconds * 3.0 + 60.0)
    client.spin_for(0.3)
    gyro_turn = None if yaw0 is None or client.gyro_yaw is None else client.gyro_yaw - yaw0
    past = _measure_turn(client, args, ask, args.turns)
    bias = still.bias_rad_s if still else 0.0
    return _report_spin(robot, args, out, script.odometry.pose.yaw, past, gyro_turn, bias,
                        duration)


def _spin_from_bag(robot: Robot, args, out: Out, ask: Ask) -> int:
    """``navkf_setup spin --bag BAG``: the spin a recording holds; the mark typed in."""
    if len(args.bag) != 1:
        raise ValueError('spin takes one --bag (one spin test)')
    turn = recorded_spin(args.bag[0], robot)
    out(f'{turn.source}: odometry turned {math.degrees(turn.odometry_turn_rad):.1f} deg, gyro '
        + ('(none)' if turn.gyro_turn_rad is None else
           f'{math.degrees(turn.gyro_turn_rad):.1f} deg over {turn.duration_s:.1f} s')
        + ('' if turn.still is None else
           f'; bias {turn.still.bias_deg_h:+.2f} deg/h from {turn.still.samples} samples '
           'standing still before the spin'))
    past = _measure_turn(None, args, ask, turn.odometry_turn_rad)
    return _report_spin(robot, args, out, turn.odometry_turn_rad, past, turn.gyro_turn_rad,
                        turn.bias_rad_s, turn.duration_s)


def _report_spin(robot: Robot, args, out: Out, odometry_turn: float, past: float,
                 gyro_turn, bias: float, duration: float) -> int:
    """Compute, print and write what a spin (live or recorded) gives."""
    try:
        result = spin_test(robot.wheel_separation_m, odometry_turn,
                           math.radians(past), gyro_turn, bias, duration, robot.gyro_scale)
    except ValueError as exc:
        if gyro_turn is None:
            raise
        # The wheelbase does not need the gyro: keep it, report the gyro.
        out(f'gyro scale not computed: {exc} (run navkf_setup selftest)')
        gyro_turn = None
        result = spin_test(robot.wheel_separation_m, odometry_turn, math.radians(past))
    out(f'odometry turn {math.degrees(result.odometry_turn_rad):.2f} deg, true '
        f'{math.degrees(result.true_turn_rad):.2f} deg, gyro '
        + ('(none)' if gyro_turn is None else f'{math.degrees(gyro_turn):.2f} deg'))
    out(f'wheel_separation {result.wheel_separation_m:.5f} m (diff_drive_controller: '
        f'wheel_separation_multiplier {result.wheel_separation_multiplier:.5f})')
    update: Dict[str, Dict[str, Any]] = {
        '/**': {'wheel_separation': round(result.wheel_separation_m, 6)},
        'ekf_node': {'wheelbase_scale_std': CALIBRATED_WHEELBASE_STD}}
    if result.gyro_scale is not None:
        out(f'gyro scale {result.gyro_scale:.5f} (gyro_driver scale)')
        update['gyro_driver'] = {'scale': round(result.gyro_scale, 6)}
    finish(update, args, out, 'navkf_setup spin')
    return EXIT_OK


def read_ends(path: str) -> Tuple[List[Tuple[float, float]], List[Tuple[float, float]]]:
    """Read ``cw|ccw X Y`` lines (end errors [m]); ``#`` starts a comment."""
    runs: Dict[str, List[Tuple[float, float]]] = {'cw': [], 'ccw': []}
    with open(path, encoding='utf-8') as f:
        for number, line in enumerate(f, 1):
            words = line.split('#')[0].split()
            if not words:
                continue
            try:
                if len(words) != 3 or words[0] not in runs:
                    raise ValueError
                runs[words[0]].append((float(words[1]), float(words[2])))
            except ValueError:
                raise ValueError(f'{path}:{number}: expected "cw|ccw X Y", got '
                                 f'{line.strip()!r}') from None
    return runs['cw'], runs['ccw']


def run_umbmark(client, robot: Robot, args, out: Out, ask: Ask) -> int:
    """``navkf_setup umbmark``: Borenstein's square both ways; E_d and E_b."""
    if args.ends:
        cw, ccw = read_ends(args.ends)
    elif getattr(args, 'bag', None):
        cw, ccw = _squares_from_bags(robot, args, out, ask)
    else:
        cw, ccw = _drive_squares(client, robot, args, out, ask)
        if cw is None:
            return EXIT_DECLINED
    result = umbmark(cw, ccw, args.side, robot.wheel_separation_m)
    out(f'centres of gravity: cw ({result.cg_cw[0]:+.4f}, {result.cg_cw[1]:+.4f}) m, ccw '
        f'({result.cg_ccw[0]:+.4f}, {result.cg_ccw[1]:+.4f}) m; E_max,syst '
        f'{result.e_max_syst_m:.4f} m')
    out(f'published formulas: E_d {result.e_d_formula:.5f}, E_b {result.e_b_formula:.5f}; '
        f'exact square: E_d {result.e_d:.5f}, E_b {result.e_b:.5f}')
    out('diff_drive_controller: left_wheel_radius_multiplier '
        f'{result.left_wheel_radius_multiplier:.5f}, right_wheel_radius_multiplier '
        f'{result.right_wheel_radius_multiplier:.5f}, wheel_separation_multiplier '
        f'{result.wheel_separation_multiplier:.5f}')
    update = {'/**': {
        'wheel_separation': round(robot.wheel_separation_m * result.e_b, 6),
        'left_wheel_radius_multiplier': round(result.left_wheel_radius_multiplier, 6),
        'right_wheel_radius_multiplier': round(result.right_wheel_radius_multiplier, 6)},
        'ekf_node': {'wheelbase_scale_std': CALIBRATED_WHEELBASE_STD,
                     'wheel_diameter_ratio_std': CALIBRATED_DIAMETER_RATIO_STD}}
    finish(update, args, out, 'navkf_setup umbmark')
    return EXIT_OK


def _squares_from_bags(robot: Robot, args, out: Out, ask: Ask):
    """Return the end errors of recorded squares (one bag a run); the ends typed in."""
    errors: Dict[bool, List[Tuple[float, float]]] = {True: [], False: []}
    for path in args.bag:
        clockwise, ox, oy = recorded_square(path, robot)
        name = f"{path} ({'cw' if clockwise else 'ccw'})"
        out(f'{name}: odometry end x {ox:+.4f} y {oy:+.4f} m')
        x, y = _ask_float(ask, f"{name}: the robot's end position from the mark, x (forward) "
                          'y (left) [m]: ', 2)
        errors[clockwise].append((x - ox, y - oy))
        out(f"{name}: end error [m]: {'cw' if clockwise else 'ccw'} {x - ox:+.5f} "
            f'{y - oy:+.5f}')
    return errors[True], errors[False]


def _drive_squares(client, robot: Robot, args, out: Out, ask: Ask):
    limits = MotionLimits(speed_m_s=args.speed)
    per_run = 4 * args.side / args.speed + 4 * (0.5 * math.pi / limits.yaw_rate_rad_s) + 4
    if not confirm([f'a {args.side:g} m square, {args.runs} times clockwise and '
                    f'{args.runs} times counter-clockwise, at {args.speed:g} m/s',
                    f'the robot stays within {args.side + 0.3:.1f} m of its start, on '
                    "the square's side",
                    f'about {per_run:.0f} s per run, {2 * args.runs * per_run:.0f} s in all'],
                   args, out, ask):
        return None, None
    client.wait_for_robot(args.connect_timeout, need_gyro=False)
    errors: Dict[bool, List[Tuple[float, float]]] = {True: [], False: []}
    for clockwise in (True, False):
        for run in range(args.runs):
            name = f"{'cw' if clockwise else 'ccw'} run {run + 1}"
            _mark(client, args, out, ask, f'{name}: put the robot on the start mark, '
                  'heading along it')
            script = MotionScript(square_path(args.side, clockwise), robot.wheel_radius_m,
                                  robot.wheel_separation_m, limits)
            client.drive(script, args.control_rate, per_run * 3.0 + 60.0)
            if args.oracle:
                x, y, _ = client.oracle_measure()
            else:
                x, y = _ask_float(ask, f"{name}: the robot's end position from the mark, "
                                  'x (forward) y (left) [m]: ', 2)
            odo = script.odometry.pose
            errors[clockwise].append((x - odo.x, y - odo.y))
            # In the --ends format, so that runs done are not lost if a later one fails.
            out(f"{name}: end error [m]: {'cw' if clockwise else 'ccw'} {x - odo.x:+.5f} "
                f'{y - odo.y:+.5f}')
    return errors[True], errors[False]


def run_gyro(client, robot: Robot, args, out: Out, ask: Ask) -> int:
    """``navkf_setup gyro``: bias, noise, the Allan plot; the scale from turns."""
    lines = [f'standing still {args.still:.0f} s']
    if args.turns:
        lines.append(f'then {args.turns:g} turns in place at '
                     f'{math.degrees(args.yaw_rate):.0f} deg/s, no travel')
    if not confirm(lines, args, out, ask):
        return EXIT_DECLINED
    client.wait_for_robot(args.connect_timeout, need_gyro=True)
    still = _still(client, args.still, out)
    if still is None:
        out('gyro: no imu/data while standing still')
        return EXIT_FINDINGS
    out(f'bias {still.bias_deg_h:+.2f} +- {still.bias_uncertainty_deg_h:.2f} deg/h, noise '
        f'{math.degrees(still.noise_std_rad_s):.4f} deg/s per sample, angle random walk '
        f'{math.degrees(still.angle_random_walk_rad_sqrt_s) * 60.0:.3f} deg/sqrt(h), bias '
        f'instability {still.bias_instability_rad_s * 3600.0 * 180.0 / math.pi:.2f} deg/h '
        f'({still.samples} samples, {still.duration_s:.0f} s)')
    if args.plot:
        write_allan_plot(args.plot, still.taus_s, still.adev_rad_s,
                         f'gyro standing still {still.duration_s:.0f} s')
        out(f'Allan deviation plot: {args.plot}')
    update: Dict[str, Dict[str, Any]] = {
        'gyro_driver': {'yaw_rate_variance': float(f'{still.noise_std_rad_s ** 2:.4g}')},
        'ekf_node': {'gyro_noise_density':
                     float(f'{still.angle_random_walk_rad_sqrt_s:.4g}')}}
    if args.turns:
        scale = _gyro_turns(client, robot, args, out, ask, still)
        update['gyro_driver']['scale'] = round(scale, 6)
    finish(update, args, out, 'navkf_setup gyro')
    return EXIT_OK


def _gyro_turns(client, robot: Robot, args, out: Out, ask: Ask, still) -> float:
    _mark(client, args, out, ask, "Mark the robot's heading on the floor")
    yaw0 = client.gyro_yaw
    script = MotionScript(spin_path(args.turns), robot.wheel_radius_m,
                          robot.wheel_separation_m, MotionLimits(yaw_rate_rad_s=args.yaw_rate))
    duration = client.drive(script, args.control_rate,
                            abs(args.turns) * 6.0 * math.pi / args.yaw_rate + 60.0)
    client.spin_for(0.3)
    past = _measure_turn(client, args, ask, args.turns)
    true_turn, scale = gyro_scale_from_turn(client.gyro_yaw - yaw0, math.radians(past),
                                            still.bias_rad_s, duration, robot.gyro_scale)
    out(f'true turn {math.degrees(true_turn):.2f} deg, gyro '
        f'{math.degrees(client.gyro_yaw - yaw0):.2f} deg: gyro_driver scale {scale:.5f}')
    return scale


COMMANDS = {'selftest': run_selftest, 'spin': run_spin, 'umbmark': run_umbmark,
            'gyro': run_gyro}
