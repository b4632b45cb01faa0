"""
Calibration: the demo's final error without and with navkf_setup's overlay (issue 14).

On fake_hardware (``params/fake_hardware.yaml``: E_d 1.003, E_b 1.01, mean radius
0.998), first makes the overlay: brings up fake_hardware, gyro_driver and motor_bridge
and runs ``navkf_setup spin`` and ``navkf_setup umbmark`` with ``--oracle`` (the floor
measurements answered from the ground truth), as a user would on the robot. Then runs
the demo (``navkf_ros.tools.demo``: all five nodes, one goal) once per ``ekf_node``
mode and overlay: without it, and with it given to every robot node after the params
file (as ``scripts/bringup_fake.sh --calibration`` does; fake_hardware, the world, does
not get it). Each run starts a fresh system with the same seed, so the world is the
same. Prints the controller's final error (ground truth against the goal) and the
estimate's (odometry against the ground truth) per run, and the ratio of the errors
without and with the overlay per mode. Target (issue 14): the encoder mode's final
error at least 5x smaller with the overlay, the ekf's no worse. ``--overlay FILE``
skips the calibration and uses FILE.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from typing import Dict, List, Optional, Sequence, Tuple

from navkf_ros.bench.fake_system import add_domain_argument, FakeSystem
from navkf_ros.installation import executable_command

#: the robot's nodes: they get the overlay (fake_hardware is the world: it does not)
ROBOT_NODES = ('gyro_driver', 'motor_bridge', 'ekf_node', 'quadratic_controller')
#: the demo's result row of the controller, and of ekf_node's own output
_ROW = r'\| {} \| ([0-9.]+) \| ([0-9.]+) \|'
_CONTROLLER = re.compile(_ROW.format(re.escape('controller (ground truth vs goal)')))
_ODOM = re.compile(_ROW.format(re.escape('estimator odom (the ekf_node output) vs ground truth')))


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the benchmark's options."""
    parser.add_argument('--goal', nargs=3, type=float, default=[10.0, 10.0, 45.0],
                        metavar=('X', 'Y', 'YAW_DEG'),
                        help="the demo's goal (default: the paper's 10 10 45)")
    parser.add_argument('--modes', default='encoder,ekf',
                        help='ekf_node modes to run, comma-separated (default encoder,ekf)')
    parser.add_argument('--overlay', default='',
                        help='use this overlay instead of calibrating first')
    parser.add_argument('--save-overlay', default='',
                        help='copy the overlay made to this file')
    parser.add_argument('--side', type=float, default=1.0,
                        help='UMBmark square side [m] (default 1)')
    parser.add_argument('--runs', type=int, default=1,
                        help='UMBmark runs per direction (default 1)')
    parser.add_argument('--umbmark-speed', type=float, default=0.1,
                        help='UMBmark speed [m/s] (default 0.1)')
    parser.add_argument('--turns', type=float, default=3.0,
                        help='spin test turns (default 3; 0: no spin test)')
    parser.add_argument('--stand', type=float, default=5.0,
                        help='seconds the robot stands before each demo goal (default 5)')
    parser.add_argument('--timeout', type=float, default=300.0,
                        help='seconds a demo run may take (default 300)')
    parser.add_argument('--keep-logs', action='store_true',
                        help="keep the nodes' logs (the folders are printed)")
    add_domain_argument(parser)


def _env(domain_id: int) -> Dict[str, str]:
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id),
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', PYTHONUNBUFFERED='1')
    return env


def _run(cmd: Sequence[str], domain_id: int, timeout_s: float) -> Tuple[int, str]:
    """Run a command to its end on the domain; return (exit code, output)."""
    try:
        proc = subprocess.run(list(cmd), env=_env(domain_id), stdout=subprocess.PIPE,
                              stderr=subprocess.STDOUT, text=True, timeout=timeout_s,
                              stdin=subprocess.DEVNULL)
    except subprocess.TimeoutExpired as exc:
        out = exc.stdout if isinstance(exc.stdout, str) else (exc.stdout or b'').decode()
        return 124, out + f'\n(timed out after {timeout_s:.0f} s)'
    return proc.returncode, proc.stdout


def make_overlay(args: argparse.Namespace, overlay: str) -> Optional[str]:
    """Run navkf_setup spin and umbmark on fake_hardware into ``overlay``; error or None."""
    setup = executable_command('navkf_setup')
    steps: List[List[str]] = []
    if args.turns:
        steps.append(['spin', '--turns', f'{args.turns:g}', '--still', '2'])
    steps.append(['umbmark', '--side', f'{args.side:g}', '--runs', str(args.runs),
                  '--speed', f'{args.umbmark_speed:g}'])
    with FakeSystem(domain_id=args.domain_id, keep_logs=args.keep_logs,
                    nodes=('fake_hardware', 'gyro_driver', 'motor_bridge')) as system:
        if args.keep_logs:
            print(f'calibration: logs in {system.dir}', flush=True)
        for step in steps:
            cmd = setup + step + ['--yes', '--oracle', '--overlay', overlay,
                                  '--params', system.params_file]
            started = time.monotonic()
            code, out = _run(cmd, system.domain_id, 900.0)
            print(f'calibration: navkf_setup {" ".join(step)} --yes --oracle: exit {code} '
                  f'({time.monotonic() - started:.0f} s)', flush=True)
            for line in out.splitlines():
                if '->' in line or line.startswith(('E_d', 'wheel_separation')):
                    print(f'    {line.strip()}')
            if code != 0:
                return f'navkf_setup {step[0]} failed (exit {code}):\n{out}'
    return None


def demo_run(args: argparse.Namespace, mode: str, overlay: str
             ) -> Tuple[Optional[Tuple[float, float]], str]:
    """
    Run the demo once in ``mode``, with the overlay ('' none).

    Returns ``((controller error [cm], odom error [cm]) or None, output)``.
    """
    extra = {name: ['--params-file', overlay] for name in ROBOT_NODES} if overlay else {}
    overrides = {'ekf_node': {'mode': mode}}
    with FakeSystem(overrides, domain_id=args.domain_id, keep_logs=args.keep_logs,
                    extra_args=extra) as system:
        if args.keep_logs:
            print(f'calibration: logs in {system.dir}', flush=True)
        cmd = executable_command('navkf_demo') + ['--goal'] + [f'{v:g}' for v in args.goal]
        cmd += ['--timeout', f'{args.timeout:g}', '--stand', f'{args.stand:g}']
        code, out = _run(cmd, system.domain_id, args.timeout + 60.0)
    found, odom = _CONTROLLER.search(out), _ODOM.search(out)
    if not found or not odom:
        return None, f'demo (exit {code}):\n{out}'
    return (float(found.group(1)), float(odom.group(1))), out


def ratio_text(without: float, with_: float) -> str:
    """Return ``without / with`` as text ('inf' when the calibrated error is zero)."""
    return f'{without / with_:.1f}x' if with_ > 0.0 else 'inf'


def run(args: argparse.Namespace) -> int:
    """Run the benchmark; 0 when every run produced its figures."""
    modes = [m.strip() for m in args.modes.split(',') if m.strip()]
    folder = tempfile.mkdtemp(prefix='navkf_calibration_')
    try:
        overlay = args.overlay
        if overlay:
            if not os.path.isfile(overlay):
                print(f'calibration: overlay {overlay} not found', file=sys.stderr)
                return 2
            overlay = os.path.abspath(overlay)
        else:
            overlay = os.path.join(folder, 'calibration.yaml')
            problem = make_overlay(args, overlay)
            if problem:
                print(f'calibration: {problem}', file=sys.stderr)
                return 1
            if args.save_overlay:
                shutil.copyfile(overlay, args.save_overlay)
        with open(overlay, encoding='utf-8') as f:
            print(f'calibration: the overlay ({overlay}):\n' + f.read(), flush=True)
        results: Dict[Tuple[str, bool], Tuple[float, float]] = {}
        for mode in modes:
            for calibrated in (False, True):
                started = time.monotonic()
                figures, out = demo_run(args, mode, overlay if calibrated else '')
                label = 'with' if calibrated else 'without'
                if figures is None:
                    print(f'calibration: {mode} {label} the overlay: no result\n{out}',
                          file=sys.stderr)
                    return 1
                results[(mode, calibrated)] = figures
                print(f'calibration: {mode} {label} the overlay: final error '
                      f'{figures[0]:.2f} cm ({time.monotonic() - started:.0f} s)',
                      flush=True)
        goal = args.goal
        print(f'\nDemo goal ({goal[0]:g} m, {goal[1]:g} m, {goal[2]:g} deg) on '
              'fake_hardware, final error [cm] (ground truth vs goal; the odometry vs '
              'the ground truth in brackets):\n')
        print('| ekf_node mode | without the overlay | with the overlay | ratio |')
        print('|---|---|---|---|')
        for mode in modes:
            (c0, o0), (c1, o1) = results[(mode, False)], results[(mode, True)]
            print(f'| {mode} | {c0:.2f} ({o0:.2f}) | {c1:.2f} ({o1:.2f}) | '
                  f'{ratio_text(c0, c1)} |')
        return 0
    finally:
        shutil.rmtree(folder, ignore_errors=True)
