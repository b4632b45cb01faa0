"""
Helpers every node shares: declared parameters, diagnostics, and the main() runner.

Parameters: each node lists :class:`ParamSpec` entries; :func:`declare_parameters`
declares them with a ParameterDescriptor (description with unit and range, read-only),
reads the values and validates type, range and choices. A bad value raises
:class:`ParameterError`, which :func:`run_node` turns into a clear log line and exit
code 2, so a misconfigured node never starts half-working.

Diagnostics: :class:`DiagnosticsPublisher` publishes diagnostic_msgs/DiagnosticArray on
``/diagnostics`` at a fixed period from status callbacks (diagnostic_updater is not
available as a wheel, so this is the small subset the nodes need), with its conventions:
status names ``"<node's full name>: <task>"``, ``hardware_id`` ``'none'`` for software.

QoS (REP 2003): :func:`sensor_qos` for subscriptions to sensor data (best effort: both
best-effort and reliable publishers reach them), :func:`default_qos` for publishers and
other subscriptions; :data:`OVERRIDABLE` lets the parameters file override any
endpoint's policies (``qos_overrides./<topic>.<publisher|subscription>.<policy>``).

Shutdown: :func:`run_node` handles SIGINT and SIGTERM itself, so that a node's
``close()`` (stop the motors, publish a last zero command) runs while the context is
still up and its messages still go out.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
import signal
import sys
from typing import Any, Callable, Dict, Iterable, List, Mapping, Optional, Sequence, Tuple

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from nav_msgs.msg import Odometry
from navkf_ros.core.estimators import EstimatorConfig
from navkf_ros.devices.motor_board import FIRMWARE_MIN_COUNTS
from navkf_ros.nodes.dds import apply_transport_environment, describe as describe_dds
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import (
    InvalidParameterTypeException, InvalidParameterValueException,
    ParameterUninitializedException)
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.qos import (
    DurabilityPolicy, HistoryPolicy, QoSPolicyKind, QoSProfile, ReliabilityPolicy)
from rclpy.qos_overriding_options import QoSOverridingOptions
from rclpy.signals import SignalHandlerOptions

#: the one source of the encoder defaults shared by the nodes (see encoder_specs)
ENCODER_DEFAULTS = EstimatorConfig()

EXIT_OK = 0
EXIT_BAD_PARAMETER = 2
EXIT_FATAL = 1
#: longest time run_node's loop waits before it looks at a pending SIGINT/SIGTERM
SPIN_PERIOD_S = 0.1
#: longest time run_node's way out (the node's close(), its destruction, the DDS
#: participant's) may take before the kernel ends the process (SIGALRM, exit status 142
#: in a shell): Fast DDS 2.14 can deadlock destroying a participant while the other
#: nodes leave at the same moment (seen when a bring-up killed by SIGKILL takes all its
#: nodes down at once). The bring-up scripts escalate to SIGKILL after 6 s themselves.
SHUTDOWN_DEADLINE_S = 5.0

OK = DiagnosticStatus.OK
WARN = DiagnosticStatus.WARN
ERROR = DiagnosticStatus.ERROR
STALE = DiagnosticStatus.STALE

#: diagnostic_updater's hardware_id of a node that drives no hardware
NO_HARDWARE = 'none'

#: the QoS policies the parameters file may override on every endpoint
OVERRIDABLE = QoSOverridingOptions(
    policy_kinds=(QoSPolicyKind.RELIABILITY, QoSPolicyKind.DURABILITY,
                  QoSPolicyKind.HISTORY, QoSPolicyKind.DEPTH))


def sensor_qos(depth: int = 50) -> QoSProfile:
    """Return the sensor-data profile (best effort, volatile, keep last ``depth``)."""
    return QoSProfile(reliability=ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.VOLATILE,
                      history=HistoryPolicy.KEEP_LAST, depth=depth)


def default_qos(depth: int = 10) -> QoSProfile:
    """Return the system-default profile (reliable, volatile, keep last ``depth``)."""
    return QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE,
                      history=HistoryPolicy.KEEP_LAST, depth=depth)


class ParameterError(ValueError):
    """A parameter has a value the node cannot run with."""


@dataclass(frozen=True)
class ParamSpec:
    """
    One declared parameter.

    Attributes
    ----------
    name:
        Parameter name.
    default:
        Default value; its Python type is the parameter's type (int values given for a
        float parameter are accepted and converted).
    description:
        What it means; the unit is appended in brackets.
    unit:
        Unit text such as ``'m'`` or ``'rad/s'`` (empty for none).
    min_value, max_value:
        Inclusive bounds for numbers (None for unbounded).
    choices:
        Allowed values (None for any).
    check:
        Extra validation: returns an error text, or None when the value is fine.
    exclusive_min:
        ``min_value`` itself is not allowed.
    read_only:
        False for the few parameters a node accepts changes of at run time (it then
        validates them in its own on-set-parameters callback).

    """

    name: str
    default: Any
    description: str
    unit: str = ''
    min_value: Optional[float] = None
    max_value: Optional[float] = None
    choices: Optional[Sequence[Any]] = None
    check: Optional[Callable[[Any], Optional[str]]] = None
    exclusive_min: bool = False
    read_only: bool = True

    def descriptor(self) -> ParameterDescriptor:
        """Build the ROS ParameterDescriptor (description, unit, range, read-only)."""
        text = self.description + (f' [{self.unit}]' if self.unit else '')
        constraints = []
        if self.min_value is not None or self.max_value is not None:
            lo = '-inf' if self.min_value is None else repr(self.min_value)
            hi = 'inf' if self.max_value is None else repr(self.max_value)
            left = '(' if self.exclusive_min else '['
            constraints.append(f'range {left}{lo}, {hi}]')
        if self.choices is not None:
            constraints.append('one of ' + ', '.join(repr(c) for c in self.choices))
        desc = ParameterDescriptor(
            name=self.name, description=text, read_only=self.read_only,
            additional_constraints='; '.join(constraints), dynamic_typing=True)
        if isinstance(self.default, bool):
            return desc
        if isinstance(self.default, int) and self.min_value is not None \
                and self.max_value is not None:
            desc.integer_range = [IntegerRange(
                from_value=int(self.min_value), to_value=int(self.max_value), step=0)]
        elif isinstance(self.default, float) and self.min_value is not None \
                and self.max_value is not None:
            desc.floating_point_range = [FloatingPointRange(
                from_value=float(self.min_value), to_value=float(self.max_value), step=0.0)]
        return desc


def _coerce(spec: ParamSpec, value: Any) -> Any:
    expected = type(spec.default)
    if expected is float and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if expected is bool:
        if not isinstance(value, bool):
            raise ParameterError(
                f"parameter '{spec.name}' must be a bool, got {value!r}")
        return value
    if expected in (int, float) and isinstance(value, bool):
        raise ParameterError(f"parameter '{spec.name}' must be a number, got {value!r}")
    if expected in (list, tuple):
        if not isinstance(value, (list, tuple)):
            raise ParameterError(f"parameter '{spec.name}' must be a list, got {value!r}")
        return list(value)
    if not isinstance(value, expected):
        raise ParameterError(
            f"parameter '{spec.name}' must be of type {expected.__name__}, got {value!r}")
    return value


def validate_value(spec: ParamSpec, value: Any) -> Any:
    """Coerce and check one value against its spec; raise ParameterError if it is bad."""
    value = _coerce(spec, value)
    if isinstance(value, float) and not math.isfinite(value):
        raise ParameterError(f"parameter '{spec.name}' must be finite, got {value!r}")
    if spec.min_value is not None:
        if value < spec.min_value or (spec.exclusive_min and value == spec.min_value):
            op = '>' if spec.exclusive_min else '>='
            raise ParameterError(
                f"parameter '{spec.name}' must be {op} {spec.min_value}, got {value!r}")
    if spec.max_value is not None and value > spec.max_value:
        raise ParameterError(
            f"parameter '{spec.name}' must be <= {spec.max_value}, got {value!r}")
    if spec.choices is not None and value not in spec.choices:
        allowed = ', '.join(repr(c) for c in spec.choices)
        raise ParameterError(
            f"parameter '{spec.name}' must be one of {allowed}, got {value!r}")
    if spec.check is not None:
        problem = spec.check(value)
        if problem:
            raise ParameterError(f"parameter '{spec.name}': {problem} (got {value!r})")
    return value


def declare_parameters(node: Node, specs: Iterable[ParamSpec]) -> Dict[str, Any]:
    """
    Declare, read and validate parameters; return ``{name: value}``.

    Raises
    ------
    ParameterError
        The first bad value, with the parameter's name, the rule and the value.

    """
    values: Dict[str, Any] = {}
    for spec in specs:
        try:
            param = node.declare_parameter(spec.name, spec.default, spec.descriptor())
            raw = param.value
        except (InvalidParameterTypeException, InvalidParameterValueException,
                ParameterUninitializedException) as exc:
            raise ParameterError(f"parameter '{spec.name}': {exc}") from exc
        values[spec.name] = validate_value(spec, raw)
    return values


def geometry_specs() -> List[ParamSpec]:
    """Parameters every node that knows the robot's geometry reads, with one meaning."""
    return [
        ParamSpec('wheel_radius', 0.033, 'Nominal wheel radius', 'm',
                  min_value=0.0, max_value=2.0, exclusive_min=True),
        ParamSpec('wheel_separation', 0.16,
                  "Distance between the wheels' contact points", 'm',
                  min_value=0.0, max_value=5.0, exclusive_min=True),
    ]


def wheel_radius_multiplier_specs() -> List[ParamSpec]:
    """
    Each wheel's radius multiplier (diff_drive_controller's names), under ``/**``.

    Read by every node that turns wheel angles into distance or speeds into wheel
    speeds (ekf_node, motor_bridge, quadratic_controller), through
    :func:`navkf_ros.core.kinematics.wheel_radii`. ``navkf_setup umbmark`` writes them.
    """
    return [
        ParamSpec(f'{side}_wheel_radius_multiplier', 1.0,
                  f"The {side} wheel's rolling radius over wheel_radius (UMBmark: "
                  f"{'2 / (E_d + 1)' if side == 'left' else '2 E_d / (E_d + 1)'})",
                  min_value=0.0, max_value=2.0, exclusive_min=True)
        for side in ('left', 'right')
    ]


def encoder_specs() -> List[ParamSpec]:
    """Return the encoder parameters that motor_bridge, ekf_node and fake_hardware read."""
    return [
        ParamSpec('ticks_per_rev', ENCODER_DEFAULTS.ticks_per_rev,
                  'Encoder counts per wheel revolution (CPR x 4 x gear ratio); must match '
                  'the wheels and the firmware', 'counts', min_value=1,
                  max_value=10_000_000),
        ParamSpec('wheel_speed_limit', ENCODER_DEFAULTS.wheel_speed_limit_rad_s,
                  'An encoder reading implying a faster wheel is dropped as damaged '
                  '(must exceed max_wheel_speed)', 'rad/s', min_value=0.0,
                  max_value=10000.0, exclusive_min=True),
    ]


def pid_rate_spec() -> ParamSpec:
    """Return the motor board firmware's PID rate, read by motor_bridge and fake_hardware."""
    return ParamSpec('pid_rate', 30.0,
                     "The firmware's PID_RATE (30 for PID_RATE 30): m arguments are counts "
                     'per frame of 1000 // PID_RATE integer ms (33 ms for 30)', 'Hz',
                     min_value=0.0, max_value=1000.0, exclusive_min=True)


def board_min_counts_spec() -> ParamSpec:
    """``board_min_counts``: the one declaration motor_bridge and quadratic_controller share."""
    return ParamSpec('board_min_counts', FIRMWARE_MIN_COUNTS,
                     'Smallest wheel target the board starts a wheel with from rest (3 with '
                     "the firmware's default gains); the bridge raises a smaller target to it "
                     'when at least half of it, else sets it to 0; the controller keeps its '
                     'speed floors at or above it', 'counts/frame', min_value=1, max_value=1000)


def cmd_vel_stamped_spec() -> ParamSpec:
    """``cmd_vel_stamped``: the one declaration motor_bridge and quadratic_controller share."""
    return ParamSpec('cmd_vel_stamped', False,
                     "cmd_vel is geometry_msgs/TwistStamped (as Jazzy's diff_drive_controller "
                     'takes it) instead of Twist')


def steady_clock() -> Clock:
    """Return a steady clock: device I/O timers run on it, so sim time cannot stall them."""
    return Clock(clock_type=ClockType.STEADY_TIME)


def frame_specs() -> List[ParamSpec]:
    """Frame and joint names shared by the nodes (REP 105)."""
    return [
        ParamSpec('left_wheel_joint', 'left_wheel_joint', 'Name of the left wheel joint',
                  check=non_empty),
        ParamSpec('right_wheel_joint', 'right_wheel_joint',
                  'Name of the right wheel joint', check=non_empty),
        ParamSpec('odom_frame', 'odom', 'Odometry frame id', check=non_empty),
        ParamSpec('base_frame', 'base_link', 'Robot base frame id', check=non_empty),
    ]


def non_empty(value: Any) -> Optional[str]:
    """Check of a string parameter: a message when it is empty or blank, else None."""
    return 'must not be empty' if not str(value).strip() else None


StatusCallback = Callable[[], Tuple[bytes, str, Mapping[str, Any]]]


@dataclass
class _Task:
    name: str
    callback: StatusCallback


@dataclass
class DiagnosticsPublisher:
    """
    Publish DiagnosticArray on ``/diagnostics`` from status callbacks at a fixed period.

    Each task's callback returns ``(level, message, values)`` where ``level`` is one of
    :data:`OK`, :data:`WARN`, :data:`ERROR`, :data:`STALE` and ``values`` a mapping whose
    items become KeyValue pairs. Status names follow diagnostic_updater's
    ``"<node name>: <task>"``, the name being the node's full name (with its namespace,
    without the leading slash) so that two namespaced robots' statuses differ.
    """

    node: Node
    hardware_id: str = NO_HARDWARE
    period_s: float = 1.0
    topic: str = '/diagnostics'
    _tasks: List[_Task] = field(default_factory=list)

    def __post_init__(self) -> None:
        """Create the publisher and the timer."""
        self._full_name = self.node.get_fully_qualified_name().lstrip('/')
        self._pub = self.node.create_publisher(DiagnosticArray, self.topic, 10)
        self._timer = self.node.create_timer(self.period_s, self.publish)

    def add(self, name: str, callback: StatusCallback) -> None:
        """Register a status task."""
        self._tasks.append(_Task(name, callback))

    def publish(self) -> None:
        """Collect every task's status and publish one array now."""
        msg = DiagnosticArray()
        msg.header.stamp = self.node.get_clock().now().to_msg()
        for task in self._tasks:
            status = DiagnosticStatus()
            status.name = f'{self._full_name}: {task.name}'
            status.hardware_id = self.hardware_id
            try:
                level, message, values = task.callback()
            except Exception as exc:  # noqa: B902 - a broken callback must not kill the node
                level, message, values = ERROR, f'diagnostic task failed: {exc!r}', {}
            status.level = level
            status.message = message
            status.values = [KeyValue(key=str(k), value=_fmt(v)) for k, v in values.items()]
            msg.status.append(status)
        self._pub.publish(msg)


def planar_odometry(stamp: Any, frame_id: str, child_frame_id: str, x_m: float, y_m: float,
                    yaw_rad: float, v_m_s: float, w_rad_s: float) -> Odometry:
    """Build an Odometry message for a planar pose and twist (covariances left zero)."""
    msg = Odometry()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.child_frame_id = child_frame_id
    msg.pose.pose.position.x = x_m
    msg.pose.pose.position.y = y_m
    msg.pose.pose.orientation.z = math.sin(0.5 * yaw_rad)
    msg.pose.pose.orientation.w = math.cos(0.5 * yaw_rad)
    msg.twist.twist.linear.x = v_m_s
    msg.twist.twist.angular.z = w_rad_s
    return msg


def _fmt(value: Any) -> str:
    if isinstance(value, float):
        return f'{value:.6g}'
    return str(value)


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
    dds_changes = apply_transport_environment()
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    if dds_changes:
        rclpy.logging.get_logger('navkf_ros').info(describe_dds(dds_changes))
    stop = {'signal': None}

    def _on_signal(signum: int, frame: Any) -> None:
        stop['signal'] = signum

    previous = {sig: signal.signal(sig, _on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    node: Optional[Node] = None
    code = EXIT_OK
    try:
        node = node_factory()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        # The wait returns at least every SPIN_PERIOD_S, so a signal is seen that soon.
        while stop['signal'] is None and rclpy.ok():
            executor.spin_once(timeout_sec=SPIN_PERIOD_S)
    except ParameterError as exc:
        code = EXIT_BAD_PARAMETER
        _report_fatal(node, f'bad parameter: {exc}')
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except _rclpy.RCLError:
        # A context shut down while the executor builds its wait set surfaces as
        # RCLError, not ExternalShutdownException: still a clean shutdown.
        if rclpy.ok():
            raise
    finally:
        _arm_shutdown_deadline(shutdown_deadline_s)
        if node is not None:
            close = getattr(node, 'close', None)
            if callable(close):
                close()
            node.destroy_node()
        rclpy.try_shutdown()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    return code


def take_queued(subscription: Any, limit: int) -> List[Tuple[Any, Dict[str, Any]]]:
    """
    Take up to ``limit`` messages already received on ``subscription``, oldest first.

    Each is ``(message, message_info)``, as a subscription callback with info gets them.
    (``handle.take_message`` is what rclpy's executor calls: rclpy has no public take;
    an rclpy without it, or a destroyed subscription, gives nothing.)
    """
    out: List[Tuple[Any, Dict[str, Any]]] = []
    while len(out) < limit:
        try:
            with subscription.handle:
                taken = subscription.handle.take_message(subscription.msg_type,
                                                         subscription.raw)
        except Exception:  # noqa: B902 - InvalidHandle, AttributeError
            return out
        if taken is None:
            return out
        out.append((taken[0], taken[1]))
    return out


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
