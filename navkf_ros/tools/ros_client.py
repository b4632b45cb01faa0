"""The life of a command-line tool's rclpy node: init, build, run, always shut down."""

from __future__ import annotations

from typing import Callable, List, TypeVar

import rclpy
from rclpy.node import Node

NodeT = TypeVar('NodeT', bound=Node)

#: exit status of a tool stopped by Ctrl-C (the shell's 128 + SIGINT)
EXIT_INTERRUPTED = 130


def run_client(ros_args: List[str], make_node: Callable[[], NodeT],
               body: Callable[[NodeT], int], interrupted: int = EXIT_INTERRUPTED,
               **init_kwargs) -> int:
    """
    Initialise rclpy, build the node, return ``body(node)``; destroy and shut down always.

    Parameters
    ----------
    ros_args
        Arguments for ``rclpy.init`` (the program name first, then any ``--ros-args``).
    make_node
        Builds the tool's node once rclpy is initialised.
    body
        The tool's work; its return value is the exit status.
    interrupted
        Exit status when the user presses Ctrl-C.
    init_kwargs
        More arguments for ``rclpy.init`` (``signal_handler_options``: a tool that must
        still publish after Ctrl-C keeps its context alive with ``SignalHandlerOptions.NO``).

    """
    rclpy.init(args=ros_args, **init_kwargs)
    try:
        node = make_node()
    except BaseException:
        rclpy.try_shutdown()
        raise
    try:
        return body(node)
    except KeyboardInterrupt:
        return interrupted
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


def with_namespace(ros_args: List[str], namespace: str) -> List[str]:
    """
    Return ``ros_args`` (``rclpy.init``'s) with the node moved into ``namespace``.

    What a tool's ``--namespace NAME`` does: ``--ros-args -r __ns:=/NAME`` (the ROS remap
    syntax, which the tools take too); relative topic, service and action names then
    resolve in ``/NAME``. An empty ``namespace`` changes nothing.
    """
    tokens = [t for t in namespace.split('/') if t]
    if not tokens:
        return list(ros_args)
    out = list(ros_args)
    if '--ros-args' not in out:
        out.append('--ros-args')
    return out + ['-r', '__ns:=/' + '/'.join(tokens)]
