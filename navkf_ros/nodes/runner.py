"""
How an executable runs its node: :func:`run_node` (the body of every ``main()``).

:func:`run_nodes` runs several nodes in one process, one context and one executor
(``navkf_robot``, :mod:`navkf_ros.nodes.robot`: ROS 2's composition done by hand, since
rclpy has no component container); :func:`run_node` is its case of one node.

Shutdown: :func:`run_node` handles SIGINT and SIGTERM itself, so that a node's
``close()`` (stop the motors, publish a last zero command) runs while the context is
still up and its messages still go out; past :data:`SHUTDOWN_DEADLINE_S` the kernel ends
the process. Also the steady clock the drivers' device timers run on.

Executor (``NAVKF_EXECUTOR``, :func:`executor_kind`): by default rclpy's
``rclpy.experimental.EventsExecutor`` where rclpy has it (the Jazzy wheels' rclpy 7.1.6
does), else its ``SingleThreadedExecutor``. The events executor handles
each ready entity from a queue in C++ where the single-threaded one rebuilds and scans a
wait set in Python at every wake-up: on the fake bring-up the robot's four nodes use
about 40-55 % of the CPU they use on the single-threaded one (``navkf_bench cpu``,
doc/benchmarks.md#cpu). What it does not have, the nodes do without: guard
conditions (gyro_driver reads in its wake thread, under a lock) and subscription
callbacks with a message_info argument (:func:`message_info_supported`).
``NAVKF_EXECUTOR=single_threaded`` goes back to the single-threaded one.
"""

from __future__ import annotations

import math
import os
import signal
import sys
from typing import Any, Callable, List, Mapping, Optional, Sequence

from navkf_ros.nodes.dds import apply_transport_environment, describe as describe_dds
from navkf_ros.nodes.parameters import ParameterError, report_own_sections
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

EXIT_OK = 0
EXIT_BAD_PARAMETER = 2
EXIT_FATAL = 1
#: longest time run_node's loop waits before it looks at a pending SIGINT/SIGTERM
SPIN_PERIOD_S = 0.1
#: longest time run_node's way out (the node's close(), its destruction, the DDS
#: participant's) may take before the kernel ends the process (SIGALRM, exit status 142
#: in a shell): Fast DDS 2.14 can deadlock destroying a participant while the other
#: nodes leave at the same moment (seen when a bring-up killed by SIGKILL takes all its
#: nodes down at once). The supervisor escalates to SIGKILL after 6 s itself.
SHUTDOWN_DEADLINE_S = 5.0
#: the environment variable that chooses the executor (:func:`executor_kind`)
EXECUTOR_ENV = 'NAVKF_EXECUTOR'
#: the executors there are: rclpy's EventsExecutor (C++, event queue) and its
#: SingleThreadedExecutor (Python, rebuilds a wait set at every wake-up)
EXECUTORS = ('events', 'single_threaded')


def steady_clock() -> Clock:
    """Return a steady clock: device I/O timers run on it, so sim time cannot stall them."""
    return Clock(clock_type=ClockType.STEADY_TIME)


def run_node(node_factory: Callable[[], Node], args: Optional[List[str]] = None,
             shutdown_deadline_s: float = SHUTDOWN_DEADLINE_S) -> int:
    """
    Run a node until shutdown; the body of every executable's ``main()``.

    The node may define ``close()``: it is called on every way out (Ctrl-C, SIGTERM,
    an error) before the node is destroyed and before the context shuts down, which is
    where drivers stop motors and close ports and the controller publishes its stop.
    From the moment the loop ends, the way out has ``shutdown_deadline_s``: past it an
    alarm (``SIGALRM``, default action) ends the process whatever thread is stuck, even
    one holding the GIL inside DDS (see :data:`SHUTDOWN_DEADLINE_S`).
    A :class:`ParameterError` from the constructor ends the process with exit code 2
    and the message on stderr and in the log. Before ``rclpy.init`` the environment gets
    the DDS transports of :mod:`navkf_ros.nodes.dds` (no shared memory).
    """
    return run_nodes([node_factory], args, shutdown_deadline_s)


def run_nodes(node_factories: Sequence[Callable[[], Node]],
              args: Optional[List[str]] = None,
              shutdown_deadline_s: float = SHUTDOWN_DEADLINE_S,
              names: Optional[Sequence[str]] = None) -> int:
    """
    Run nodes in one process, one context and one executor, as :func:`run_node` runs one.

    The nodes are made in order and closed (``close()``) and destroyed in the reverse
    order: the controller's stop goes out before the motor bridge stops the motors and
    closes its port. A :class:`ParameterError` in any constructor ends them all (exit 2),
    its message headed by that node's name from ``names`` (one per factory), since in one
    process the logger of a node not made yet cannot say whose parameter it was.
    """
    try:
        kind = executor_kind()
    except ValueError as exc:
        print(f'navkf_ros: {exc}', file=sys.stderr, flush=True)
        return EXIT_BAD_PARAMETER
    dds_changes = apply_transport_environment()
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    logger = rclpy.logging.get_logger('navkf_ros')
    if dds_changes:
        logger.info(describe_dds(dds_changes))
    logger.info(f'executor: {kind} (NAVKF_EXECUTOR=single_threaded or events chooses)')
    stop = {'signal': None}

    def _on_signal(signum: int, frame: Any) -> None:
        stop['signal'] = signum

    previous = {sig: signal.signal(sig, _on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    nodes: List[Node] = []
    code = EXIT_OK
    try:
        executor = make_executor(kind)
        for factory in node_factories:
            nodes.append(factory())
            report_own_sections(nodes[-1], sys.argv if args is None else args)
            executor.add_node(nodes[-1])
        # The wait returns at least every SPIN_PERIOD_S, so a signal is seen that soon.
        while stop['signal'] is None and rclpy.ok():
            executor.spin_once(timeout_sec=SPIN_PERIOD_S)
    except ParameterError as exc:
        code = EXIT_BAD_PARAMETER
        whose = f'{names[len(nodes)]}: ' if names and len(nodes) < len(names) else ''
        _report_fatal(nodes[-1] if nodes else None, f'{whose}bad parameter: {exc}')
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except _rclpy.RCLError:
        # A context shut down while the executor builds its wait set surfaces as
        # RCLError, not ExternalShutdownException: still a clean shutdown.
        if rclpy.ok():
            raise
    finally:
        _arm_shutdown_deadline(shutdown_deadline_s)
        for node in reversed(nodes):
            close = getattr(node, 'close', None)
            if callable(close):
                close()
        for node in reversed(nodes):
            node.destroy_node()
        rclpy.try_shutdown()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    return code


def events_executor_class() -> Optional[Callable[..., Any]]:
    """Return rclpy's EventsExecutor, or None in an rclpy without it (older Jazzy builds)."""
    try:
        from rclpy.experimental import EventsExecutor
    except ImportError:
        return None
    return EventsExecutor


def executor_kind(environ: Optional[Mapping[str, str]] = None) -> str:
    """
    Return the executor the nodes run on: ``events`` or ``single_threaded``.

    From ``NAVKF_EXECUTOR`` (:data:`EXECUTOR_ENV`): ``auto`` or unset is ``events`` where
    rclpy has it, else ``single_threaded``; ``events`` asked for in an rclpy without it,
    or any other value, is a :class:`ValueError` that says which values there are.
    """
    environ = os.environ if environ is None else environ
    value = environ.get(EXECUTOR_ENV, '').strip().lower().replace('-', '_') or 'auto'
    have_events = events_executor_class() is not None
    if value == 'auto':
        return 'events' if have_events else 'single_threaded'
    if value not in EXECUTORS:
        choices = ', '.join(('auto',) + EXECUTORS)
        raise ValueError(f'{EXECUTOR_ENV}={environ.get(EXECUTOR_ENV)!r}: use one of {choices}')
    if value == 'events' and not have_events:
        raise ValueError(f'{EXECUTOR_ENV}=events: this rclpy has no '
                         'rclpy.experimental.EventsExecutor (update ROS 2 Jazzy, or use '
                         'single_threaded)')
    return value


def message_info_supported(environ: Optional[Mapping[str, str]] = None) -> bool:
    """
    Whether subscription callbacks may take a message_info argument in this process.

    rclpy 7.1.6's EventsExecutor fails on them (``SystemError: null argument to internal
    routine`` in ``spin_once``), so a node asks before it subscribes with one. A value of
    ``NAVKF_EXECUTOR`` that :func:`executor_kind` refuses counts as no.
    """
    try:
        return executor_kind(environ) == 'single_threaded'
    except ValueError:
        return False


def make_executor(kind: str) -> Any:
    """Return a new executor of ``kind`` (see :func:`executor_kind`)."""
    if kind == 'events':
        events = events_executor_class()
        assert events is not None, 'executor_kind() returns events only where rclpy has it'
        return events()
    return SingleThreadedExecutor()


def _arm_shutdown_deadline(deadline_s: float) -> None:
    """Have the kernel end this process ``deadline_s`` from now unless it exits first."""
    if deadline_s <= 0 or not hasattr(signal, 'alarm'):
        return
    signal.signal(signal.SIGALRM, signal.SIG_DFL)
    signal.alarm(max(1, math.ceil(deadline_s)))


def _report_fatal(node: Optional[Node], text: str) -> None:
    print(text, file=sys.stderr, flush=True)
    if node is not None:
        node.get_logger().fatal(text)
    else:
        rclpy.logging.get_logger('navkf_ros').fatal(text)
