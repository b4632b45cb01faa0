"""
Declared parameters: :class:`ParamSpec`, its validation, and their declaration on a node.

Each node lists :class:`ParamSpec` entries; :func:`declare_parameters` declares them with
a ParameterDescriptor (description with unit and range, read-only), reads the values and
validates type, range and choices. A bad value raises :class:`ParameterError`, which
:func:`navkf_ros.nodes.runner.run_node` turns into a clear log line and exit code 2, so
a misconfigured node never starts half-working. The declarations several nodes share
are in :mod:`navkf_ros.nodes.shared_parameters`.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any, Callable, Dict, Iterable, Optional, Sequence

from navkf_ros.core.params_file import (
    fully_qualified_name, load as load_params_file, own_sections, ParamsFileError)
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.exceptions import (
    InvalidParameterTypeException, InvalidParameterValueException,
    ParameterUninitializedException)
from rclpy.node import Node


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


def non_empty(value: Any) -> Optional[str]:
    """Check of a string parameter: a message when it is empty or blank, else None."""
    return 'must not be empty' if not str(value).strip() else None


def params_files_of(argv: Sequence[str]) -> list:
    """Return the ``--params-file`` paths among the ``--ros-args`` of a command line."""
    files = []
    in_ros_args = False
    args = list(argv)
    for k, arg in enumerate(args):
        if arg == '--ros-args':
            in_ros_args = True
        elif arg == '--':
            in_ros_args = False
        elif in_ros_args and arg == '--params-file' and k + 1 < len(args):
            files.append(args[k + 1])
    return files


def report_own_sections(node: Node, argv: Sequence[str]) -> None:
    """
    Log, for each params file the node was given, when none of its sections names the node.

    A section for the node's name in another namespace (``motor_bridge:`` is the root's,
    a node in ``/r1`` does not take it) is a WARN that says how to write it
    (``/**/motor_bridge:``); a file with no section for the node's name at all (a
    calibration overlay for other nodes) is an INFO line.
    """
    name, namespace = node.get_name(), node.get_namespace()
    for path in params_files_of(argv):
        try:
            sections = list(load_params_file(path, missing_ok=False))
        except ParamsFileError:
            continue   # rcl already refused a file it cannot parse
        if own_sections(sections, name, namespace):
            continue
        named = [s for s in sections if s.rstrip('/').split('/')[-1] == name]
        if named:
            node.get_logger().warning(
                f"params file {path}: its section{'s' if len(named) > 1 else ''} "
                f"{', '.join(repr(s) for s in named)} "
                f"{'do' if len(named) > 1 else 'does'} not apply to this node "
                f"({fully_qualified_name(name, namespace)}): it runs on the file's /** "
                f"values and its defaults; write the section as '/**/{name}' (any "
                f"namespace) or '{fully_qualified_name(name, namespace)}'")
        else:
            node.get_logger().info(
                f'params file {path} has no section for {name} (only for '
                f"{', '.join(sections) or 'nothing'})")
