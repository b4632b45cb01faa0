"""
navkf_setup's ROS side: a thin client over the running nodes' topics.

Subscribes ``joint_states`` (motor_bridge: the wheel angles) and ``imu/data``
(gyro_driver: yaw and yaw rate), publishes ``wheel_commands`` (std_msgs/
Float64MultiArray ``[left, right]`` rad/s) and, with ``--oracle``, calls fake_hardware's
``floor_mark`` / ``floor_measure`` services. :meth:`SetupClient.drive` runs a sans-I/O
driver (a :class:`~navkf_ros.core.calibration.motion.MotionScript` or a
:class:`~navkf_ros.core.calibration.selftest.SelfTest`) at ``control_rate``; the wheels
are commanded to zero when it ends, on a timeout, and on any exception (Ctrl-C too).
"""

from __future__ import annotations

import json
import math
import time
from typing import Callable, Dict, List, Optional, Tuple

from navkf_ros.core.kinematics import AngleUnwrapper, yaw_from_quaternion
from navkf_ros.nodes.qos import default_qos, sensor_qos
from rcl_interfaces.msg import ParameterType
from rcl_interfaces.srv import GetParameters
import rclpy
from rclpy.node import Node
from rclpy.parameter import parameter_value_to_python
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger


class SetupError(RuntimeError):
    """The robot does not answer as the tool needs (no data, a service failed)."""


class SetupClient(Node):
    """The tool's node: wheel angles and gyro in, wheel commands out."""

    def __init__(self, left_joint: str = 'left_wheel_joint',
                 right_joint: str = 'right_wheel_joint',
                 oracle_node: str = 'fake_hardware') -> None:
        super().__init__('navkf_setup')
        self.left_joint, self.right_joint = left_joint, right_joint
        self.wheels: Optional[Tuple[float, float]] = None
        self.wheels_time = 0.0
        self.wheels_stamp = 0.0
        self.gyro: List[Tuple[float, float, float]] = []   # (stamp s, yaw, rate) unread
        self.gyro_count = 0
        self.gyro_yaw: Optional[float] = None
        self._unwrap = AngleUnwrapper()
        self._pub = self.create_publisher(Float64MultiArray, 'wheel_commands', default_qos())
        self.create_subscription(JointState, 'joint_states', self._on_joints, sensor_qos())
        self.create_subscription(Imu, 'imu/data', self._on_imu, sensor_qos(200))
        self._mark = self.create_client(Trigger, f'{oracle_node}/floor_mark')
        self._measure = self.create_client(Trigger, f'{oracle_node}/floor_measure')

    # -- input --------------------------------------------------------------------
    def _on_joints(self, msg: JointState) -> None:
        try:
            left = msg.position[list(msg.name).index(self.left_joint)]
            right = msg.position[list(msg.name).index(self.right_joint)]
        except (ValueError, IndexError):
            return
        if math.isfinite(left) and math.isfinite(right):
            self.wheels = (float(left), float(right))
            self.wheels_time = time.monotonic()
            stamp = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
            # motor_bridge stamps each reading when it arrives: the speeds need its
            # times, not when this process got round to reading it.
            self.wheels_stamp = stamp if stamp > 0.0 else time.time()

    def _on_imu(self, msg: Imu) -> None:
        q = msg.orientation
        yaw = yaw_from_quaternion(q.x, q.y, q.z, q.w)
        rate = msg.angular_velocity.z
        if not (math.isfinite(yaw) and math.isfinite(rate)):
            return
        stamp = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
        self.gyro_yaw = self._unwrap.update(yaw)
        self.gyro.append((stamp, self.gyro_yaw, float(rate)))
        self.gyro_count += 1

    def take_gyro(self) -> List[Tuple[float, float, float]]:
        """Return the gyro samples received since the last call."""
        samples, self.gyro = self.gyro, []
        return samples

    # -- output -------------------------------------------------------------------
    def command(self, left_rad_s: float, right_rad_s: float) -> None:
        """Publish one wheel command [rad/s]."""
        self._pub.publish(Float64MultiArray(data=[float(left_rad_s), float(right_rad_s)]))

    def stop(self, repeats: int = 5) -> None:
        """Command the wheels to zero a few times (a lost message must not leave them on)."""
        for _ in range(repeats):
            self.command(0.0, 0.0)
            rclpy.spin_once(self, timeout_sec=0.02)

    # -- waiting and driving --------------------------------------------------------
    def spin_for(self, seconds: float, until: Callable[[], bool] = lambda: False) -> bool:
        """Spin for ``seconds`` or until ``until()``; return ``until()``."""
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline and not until():
            rclpy.spin_once(self, timeout_sec=0.02)
        return until()

    def wait_for_robot(self, timeout_s: float, need_gyro: bool) -> None:
        """Wait for joint_states (and imu/data) and for motor_bridge's subscription."""
        ok = self.spin_for(timeout_s, lambda: self.wheels is not None
                           and self._pub.get_subscription_count() > 0
                           and (not need_gyro or self.gyro_yaw is not None))
        if not ok:
            missing = [name for name, bad in (
                ('joint_states', self.wheels is None),
                ('a wheel_commands subscriber (motor_bridge)',
                 self._pub.get_subscription_count() == 0),
                ('imu/data', need_gyro and self.gyro_yaw is None)) if bad]
            raise SetupError(f'no {", ".join(missing)} after {timeout_s:.0f} s: are '
                             'motor_bridge and gyro_driver running (same ROS_DOMAIN_ID)?')

    def drive(self, driver, control_rate_hz: float, timeout_s: float,
              stale_s: float = 2.0) -> float:
        """
        Run ``driver`` until it returns None; return the time it took [s].

        ``driver.step(t, left, right)`` gives the wheel commands, ``t`` the stamp of the
        joint reading on the run's clock (the same reading twice: the same ``t``); if it
        has ``feed_gyro`` it gets every gyro sample first, by its stamp. Stale
        joint_states (older than ``stale_s``) stop the wheels and raise
        :class:`SetupError`.
        """
        period = 1.0 / control_rate_hz
        t0 = time.monotonic()
        feed = getattr(driver, 'feed_gyro', None)
        self.take_gyro()
        stamp0: Optional[float] = None   # the gyro's stamps, on the loop's clock
        joint0 = self.wheels_stamp - (time.monotonic() - t0)   # the same for the joints
        try:
            next_tick = t0
            while True:
                now = time.monotonic()
                if now - t0 > timeout_s:
                    raise SetupError(f'the run did not end within {timeout_s:.0f} s')
                if now - self.wheels_time > stale_s:
                    raise SetupError(f'joint_states stopped for {now - self.wheels_time:.1f}'
                                     ' s: stopped')
                if feed is not None:
                    for stamp, yaw, rate in self.take_gyro():
                        if stamp0 is None:
                            stamp0 = stamp - (now - t0)
                        feed(stamp - stamp0, yaw, rate)
                command = driver.step(self.wheels_stamp - joint0, *self.wheels)
                if command is None:
                    return now - t0
                self.command(*command)
                # Late (a busy machine): catch up from now, and read what arrived anyway.
                next_tick = max(next_tick + period, time.monotonic())
                rclpy.spin_once(self, timeout_sec=0.0)
                while time.monotonic() < next_tick:
                    rclpy.spin_once(self, timeout_sec=max(0.0, next_tick - time.monotonic()))
        finally:
            self.stop()

    def node_parameters(self, node: str, names: List[str],
                        timeout_s: float = 3.0) -> Dict[str, object]:
        """Return the values ``node`` runs with (its get_parameters service); {} if none."""
        # relative: in this client's namespace (navkf_setup --namespace)
        client = self.create_client(GetParameters, f'{node}/get_parameters')
        try:
            if not client.wait_for_service(timeout_sec=timeout_s):
                return {}
            future = client.call_async(GetParameters.Request(names=list(names)))
            self.spin_for(timeout_s, future.done)
            if not future.done() or future.result() is None:
                return {}
            return {name: parameter_value_to_python(value)
                    for name, value in zip(names, future.result().values)
                    if value.type != ParameterType.PARAMETER_NOT_SET}
        finally:
            self.destroy_client(client)

    # -- the floor oracle (fake_hardware) ---------------------------------------------
    def _call(self, client, timeout_s: float = 5.0) -> str:
        if not client.wait_for_service(timeout_sec=timeout_s):
            raise SetupError(f'no service {client.srv_name}: is fake_hardware running?')
        future = client.call_async(Trigger.Request())
        self.spin_for(timeout_s, future.done)
        if not future.done() or not future.result().success:
            reason = future.result().message if future.done() else 'no answer'
            raise SetupError(f'{client.srv_name} failed: {reason}')
        return future.result().message

    def oracle_mark(self) -> None:
        """Put the floor mark under the simulated robot."""
        self._call(self._mark)

    def oracle_measure(self) -> Tuple[float, float, float]:
        """Return the simulated robot's (x [m], y [m], yaw [deg]) in the mark's frame."""
        data = json.loads(self._call(self._measure))
        return float(data['x']), float(data['y']), float(data['yaw_deg'])
