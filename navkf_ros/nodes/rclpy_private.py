"""
The one use of a private rclpy interface: taking queued messages outside the executor.

rclpy has no public "take" of a subscription's queued messages; :func:`take_queued`
calls ``subscription.handle.take_message``, which is what rclpy's executor itself
calls (``rclpy.executors.Executor._take_subscription``). Nothing else in the package
touches rclpy's private parts; ``test/test_rclpy_private.py`` fails loudly when an
rclpy release changes this call.
"""

from __future__ import annotations

from typing import Any, Dict, List, Tuple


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
