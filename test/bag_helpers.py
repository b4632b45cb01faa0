"""
Bags for the replay tests: a simulated drive written with rosbags, in every storage.

:func:`simulated_drive` runs the simulator and the gyro model through the sensor feed
(the loop table2 uses) and keeps every sample it fed; :func:`write_bag` writes such
samples as ``joint_states`` / ``imu/data`` / ``ground_truth/odom`` messages into a
rosbag2 (MCAP or sqlite3) or a ROS 1 bag. Tests change the sample lists to make bad bags.

Other robots' bags: :func:`messages` takes the topic and joint names and the way the IMU
leaves out its orientation; :func:`robot_description` (a URDF such as
:data:`TURTLEBOT3_URDF`), :func:`foreign_odometry` (a robot driver's own ``odom``) and
:func:`reference_messages` (a position reference of any of the types navkf_replay
scores against) add the rest.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
from pathlib import Path
from typing import Dict, List, Optional, Sequence, Tuple

from navkf_ros.core.estimators import EstimatorConfig, ESTIMATORS, make_estimator
from navkf_ros.core.estimators.reorder import GYRO, StampOrderBuffer
from navkf_ros.core.kinematics import inverse_kinematics, Pose2D
from navkf_ros.sim.gyro_model import GyroSensorModel
from navkf_ros.sim.sensor_feed import SensorFeed
from navkf_ros.sim.simulator import RobotSimulator
from navkf_ros.tools.bag_io import flush_writer

#: Stamps start here (a wall-clock-like epoch, as a real robot's are).
EPOCH_S = 1_700_000_000.0

Wheel = Tuple[float, float, float]           # t_s, left_rad, right_rad
Gyro = Tuple[float, float, float]            # t_s, yaw_rad, rate_rad_s
Truth = Tuple[float, float, float, float]    # t_s, x, y, yaw


@dataclass
class Drive:
    """A simulated run: its samples and what each estimator made of them, live."""

    wheels: List[Wheel] = field(default_factory=list)
    gyro: List[Gyro] = field(default_factory=list)
    truth: List[Truth] = field(default_factory=list)
    final: Dict[str, Pose2D] = field(default_factory=dict)


class _Shifted:
    """
    An estimator fed through the feed with the bag's stamps (the epoch added).

    Through the stamp-order buffer, as ``ekf_node`` fuses (call :meth:`flush` at the end).
    """

    def __init__(self, est) -> None:
        self.est = est
        self._buffer = StampOrderBuffer()

    def update_gyro(self, t_s, yaw_rad=None, yaw_rate_rad_s=None):
        self._take(self._buffer.push_gyro(EPOCH_S + t_s, yaw_rad))

    def update_wheels(self, t_s, left_rad, right_rad):
        self._take(self._buffer.push_wheels(EPOCH_S + t_s, left_rad, right_rad))

    def flush(self):
        self._take(self._buffer.flush())

    def _take(self, released):
        for r in released:
            if r.kind == GYRO:
                self.est.update_gyro(r.t_s, yaw_rad=r.a)
            else:
                self.est.update_wheels(r.t_s, r.a, r.b)


class _Tap:
    """Takes the feed's samples like an estimator and keeps them."""

    def __init__(self, drive: Drive) -> None:
        self._drive = drive
        self._last: Optional[Tuple[float, float]] = None

    def update_gyro(self, t_s, yaw_rad=None, yaw_rate_rad_s=None):
        rate = 0.0
        if self._last is not None and t_s > self._last[0]:
            rate = (yaw_rad - self._last[1]) / (t_s - self._last[0])
        self._last = (t_s, yaw_rad)
        self._drive.gyro.append((EPOCH_S + t_s, yaw_rad, rate))

    def update_wheels(self, t_s, left_rad, right_rad):
        self._drive.wheels.append((EPOCH_S + t_s, left_rad, right_rad))


def simulated_drive(seconds: float = 8.0, seed: int = 3,
                    config: EstimatorConfig = EstimatorConfig(), motion=None,
                    wheels=None) -> Drive:
    """
    Drive an arc for ``seconds`` after 1 s standing; every estimator fed live.

    ``motion(t_s)`` returns the ``(v, w)`` to drive at instead (m/s, rad/s);
    ``wheels(t_s, left_rad, right_rad)`` the wheel speeds [rad/s] from the encoder angles
    (a :class:`navkf_ros.core.calibration.motion.MotionScript`'s ``step``; None: stop).
    """
    sim = RobotSimulator(seed=seed)
    sensor = GyroSensorModel(seed=seed + 1)
    drive = Drive()
    estimators = {m: make_estimator(m, config) for m in ESTIMATORS}

    def on_wheels(t_s: float, left: float, right: float) -> None:
        if wheels is not None:
            sim.set_wheel_targets(*(wheels(t_s, left, right) or (0.0, 0.0)))
        else:
            if motion is not None:
                v, w = motion(t_s)
            else:
                v, w = (0.25, 0.3) if 1.0 <= t_s < seconds - 1.0 else (0.0, 0.0)
            sim.set_wheel_targets(*inverse_kinematics(v, w, 0.033, 0.16))
        p = sim.pose
        drive.truth.append((EPOCH_S + t_s, p.x, p.y, p.yaw))

    # Stamps in whole milliseconds, as table2's clock: exact in binary after the epoch.
    fed = [_Shifted(e) for e in estimators.values()]
    feed = SensorFeed(sim, [_Tap(drive)] + fed, sensor,
                      'angle',
                      0.01, 0.02, 0.007, on_wheels=on_wheels, clock=lambda: sim.steps / 1000.0)
    feed.run_until(seconds)
    for f in fed:
        f.flush()
    drive.final = {m: e.pose for m, e in estimators.items()}
    return drive


def _quat(yaw: float):
    return 0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0)


def _time(store, t_s: float):
    sec = int(math.floor(t_s))
    return store.types['builtin_interfaces/msg/Time'](sec=sec, nanosec=round((t_s - sec) * 1e9))


def messages(store, drive: Drive, joints: Sequence[str] = ('left_wheel_joint',
                                                           'right_wheel_joint'),
             orientation='yes', wheel_topic: str = '/joint_states',
             imu_topic: str = '/imu/data', truth: bool = True):
    """
    Return ``(topic, msgtype, recv_s, message)`` of a drive, in receive order.

    ``orientation``: ``'yes'`` (the gyro's yaw), ``'cov-1'`` (``orientation_covariance[0]``
    -1, REP 145), ``'zero'`` (an all-zero quaternion and a zero covariance: a driver that
    does not fill it), ``'nan'`` (NaN quaternions: every sample unusable); False is
    ``'cov-1'``, True ``'yes'``.
    """
    orientation = {True: 'yes', False: 'cov-1'}.get(orientation, orientation)
    import numpy as np
    T = store.types
    header = T['std_msgs/msg/Header']
    q_t, v_t = T['geometry_msgs/msg/Quaternion'], T['geometry_msgs/msg/Vector3']
    out = []
    for t, left, right in drive.wheels:
        msg = T['sensor_msgs/msg/JointState'](
            header=header(stamp=_time(store, t), frame_id=''), name=list(joints),
            position=np.array([left, right], dtype=np.float64),
            velocity=np.array([0.0, 0.0]), effort=np.array([], dtype=np.float64))
        out.append((wheel_topic, 'sensor_msgs/msg/JointState', t, msg))
    for t, yaw, rate in drive.gyro:
        x, y, z, w = _quat(yaw)
        cov = np.zeros(9)
        if orientation == 'cov-1':
            cov[0] = -1.0
        elif orientation == 'zero':
            x = y = z = w = 0.0
        elif orientation == 'nan':
            x = y = z = w = math.nan
        msg = T['sensor_msgs/msg/Imu'](
            header=header(stamp=_time(store, t), frame_id='imu_link'),
            orientation=q_t(x=x, y=y, z=z, w=w), orientation_covariance=cov,
            angular_velocity=v_t(x=0.0, y=0.0, z=rate), angular_velocity_covariance=np.zeros(9),
            linear_acceleration=v_t(x=0.0, y=0.0, z=0.0),
            linear_acceleration_covariance=np.array([-1.0] + [0.0] * 8))
        out.append((imu_topic, 'sensor_msgs/msg/Imu', t, msg))
    for t, px, py, yaw in (drive.truth if truth else []):
        msg = odometry(store, t, px, py, yaw)
        out.append(('/ground_truth/odom', 'nav_msgs/msg/Odometry', t, msg))
    out.sort(key=lambda m: m[2])
    return out


def odometry(store, t_s: float, x: float, y: float, yaw: float):
    """Return a nav_msgs/Odometry at a planar pose."""
    import numpy as np
    T = store.types
    qx, qy, qz, qw = _quat(yaw)
    pose = T['geometry_msgs/msg/PoseWithCovariance'](
        pose=T['geometry_msgs/msg/Pose'](
            position=T['geometry_msgs/msg/Point'](x=x, y=y, z=0.0),
            orientation=T['geometry_msgs/msg/Quaternion'](x=qx, y=qy, z=qz, w=qw)),
        covariance=np.zeros(36))
    v3 = T['geometry_msgs/msg/Vector3']
    twist = T['geometry_msgs/msg/TwistWithCovariance'](
        twist=T['geometry_msgs/msg/Twist'](linear=v3(x=0.0, y=0.0, z=0.0),
                                           angular=v3(x=0.0, y=0.0, z=0.0)),
        covariance=np.zeros(36))
    return T['nav_msgs/msg/Odometry'](
        header=T['std_msgs/msg/Header'](stamp=_time(store, t_s), frame_id='odom'),
        child_frame_id='base_link', pose=pose, twist=twist)


def write_bag(path: Path, items, storage: str = 'mcap', crash_after: Optional[int] = None,
              flush_every: int = 100) -> Path:
    """
    Write ``(topic, msgtype, recv_s, message)`` items as a bag; return its path.

    ``storage``: ``'mcap'``, ``'sqlite3'`` (rosbag2) or ``'rosbag1'`` (``path`` is then
    the ``.bag`` file). ``recv_s`` becomes the bag's receive time. With ``crash_after``
    the writer is flushed every ``flush_every`` messages as navkf_record does, and left
    unclosed after that many messages: the bag a killed recorder leaves.
    """
    from rosbags.typesys import get_typestore, Stores
    if storage == 'rosbag1':
        from rosbags.rosbag1 import Writer as Writer1
        store2 = get_typestore(Stores.ROS2_JAZZY)
        store1 = get_typestore(Stores.ROS1_NOETIC)
        conns = {}
        with Writer1(path) as writer:
            for topic, typ, t, msg in items:
                if topic not in conns:
                    conns[topic] = writer.add_connection(topic, typ, typestore=store1)
                raw = store2.cdr_to_ros1(store2.serialize_cdr(msg, typ), typ)
                writer.write(conns[topic], int(t * 1e9), raw)
        return path
    from rosbags.rosbag2 import StoragePlugin, Writer
    store = get_typestore(Stores.ROS2_JAZZY)
    plugin = StoragePlugin.MCAP if storage == 'mcap' else StoragePlugin.SQLITE3
    conns = {}
    writer = Writer(path, version=9, storage_plugin=plugin)
    writer.open()
    for n, (topic, typ, t, msg) in enumerate(items):
        if crash_after is not None:
            if n == crash_after:
                # What a kill leaves: the MCAP file without the open chunk, summary and
                # footer; the sqlite3 file without the last transaction; no metadata.
                if storage == 'mcap':
                    writer.storage.bio.close()
                else:
                    writer.storage.conn.close()   # uncommitted rows rolled back
                return path
            if n % flush_every == 0:
                flush_writer(writer)
        key = (topic, typ)
        if key not in conns:
            conns[key] = writer.add_connection(topic, typ, typestore=store)
        data = msg if isinstance(msg, (bytes, memoryview)) else store.serialize_cdr(msg, typ)
        writer.write(conns[key], int(round(t * 1e9)), data)
    writer.close()
    return path


#: A TurtleBot3 Burger's URDF as robot_state_publisher publishes it (the parts that
#: matter: continuous wheel joints at y = +-0.08 m, wheel cylinders of radius 0.033 m).
TURTLEBOT3_URDF = """<?xml version="1.0" ?>
<robot name="turtlebot3_burger">
  <link name="base_footprint"/>
  <joint name="base_joint" type="fixed">
    <parent link="base_footprint"/><child link="base_link"/>
    <origin xyz="0.0 0.0 0.010" rpy="0 0 0"/>
  </joint>
  <link name="base_link">
    <collision><origin xyz="-0.032 0 0.070"/>
      <geometry><box size="0.140 0.140 0.143"/></geometry></collision>
  </link>
  <joint name="wheel_left_joint" type="continuous">
    <parent link="base_link"/><child link="wheel_left_link"/>
    <origin xyz="0.0 0.08 0.023" rpy="-1.57 0 0"/><axis xyz="0 0 1"/>
  </joint>
  <link name="wheel_left_link">
    <visual><geometry>
      <mesh filename="package://turtlebot3_description/meshes/wheels/left_tire.stl"/>
    </geometry></visual>
    <collision><geometry><cylinder length="0.018" radius="0.033"/></geometry></collision>
  </link>
  <joint name="wheel_right_joint" type="continuous">
    <parent link="base_link"/><child link="wheel_right_link"/>
    <origin xyz="0.0 -0.080 0.023" rpy="-1.57 0 0"/><axis xyz="0 0 1"/>
  </joint>
  <link name="wheel_right_link">
    <collision><geometry><cylinder length="0.018" radius="0.033"/></geometry></collision>
  </link>
  <joint name="caster_back_joint" type="fixed">
    <parent link="base_link"/><child link="caster_back_link"/>
    <origin xyz="-0.081 0 -0.004" rpy="-1.57 0 0"/>
  </joint>
  <link name="caster_back_link"/>
  <joint name="imu_joint" type="fixed">
    <parent link="base_link"/><child link="imu_link"/><origin xyz="-0.032 0 0.068"/>
  </joint>
  <link name="imu_link"/>
</robot>
"""


def robot_description(store, text: str, t_s: float, topic: str = '/robot_description'):
    """Return the ``(topic, type, recv_s, message)`` of a latched URDF String."""
    return (topic, 'std_msgs/msg/String', t_s, store.types['std_msgs/msg/String'](data=text))


def foreign_odometry(store, drive: Drive, topic: str = '/odom', child: str = 'base_footprint',
                     scale: float = 1.3):
    """
    Return a robot driver's own ``odom``: stamped like the wheels, its poses its own.

    A different child frame than ekf_node's, and poses off the truth by ``scale``: what
    a comparison with the package's estimate must not use.
    """
    out = []
    for (t, _, _), (_, x, y, yaw) in zip(drive.wheels, drive.truth):
        msg = odometry(store, t, scale * x, scale * y, scale * yaw)
        msg.child_frame_id = child
        out.append((topic, 'nav_msgs/msg/Odometry', t, msg))
    return out


def transformed(drive: Drive, theta: float, tx: float, ty: float, every: int = 10):
    """Return the drive's true positions ``(t, x, y)`` in a frame rotated and moved."""
    c, s = math.cos(theta), math.sin(theta)
    return [(t, c * x - s * y + tx, s * x + c * y + ty) for t, x, y, _ in drive.truth[::every]]


#: The origin of the NavSatFix references (a field near Zurich).
FIX0 = (47.3769, 8.5417)


def local_to_geodetic(east: float, north: float):
    """Invert navkf_ros.core.track_score.geodetic_to_local around :data:`FIX0`."""
    from navkf_ros.core.track_score import geodetic_to_local
    e1, n1 = geodetic_to_local(FIX0[0] + 1e-3, FIX0[1] + 1e-3, *FIX0)
    return FIX0[0] + north / n1 * 1e-3, FIX0[1] + east / e1 * 1e-3


def reference_messages(store, points, msgtype: str, topic: str = '/uwb',
                       no_fix: bool = False):
    """Return position-only reference messages of ``msgtype`` at ``points`` (t, x, y)."""
    import numpy as np
    T = store.types
    out = []
    for t, x, y in points:
        header = T['std_msgs/msg/Header'](stamp=_time(store, t), frame_id='map')
        point = T['geometry_msgs/msg/Point'](x=x, y=y, z=0.0)
        pose = T['geometry_msgs/msg/Pose'](
            position=point, orientation=T['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0,
                                                                          z=0.0, w=1.0))
        if msgtype == 'nav_msgs/msg/Odometry':
            msg = odometry(store, t, x, y, 0.0)
        elif msgtype == 'geometry_msgs/msg/PoseStamped':
            msg = T[msgtype](header=header, pose=pose)
        elif msgtype == 'geometry_msgs/msg/PoseWithCovarianceStamped':
            msg = T[msgtype](header=header, pose=T['geometry_msgs/msg/PoseWithCovariance'](
                pose=pose, covariance=np.zeros(36)))
        elif msgtype == 'geometry_msgs/msg/PointStamped':
            msg = T[msgtype](header=header, point=point)
        else:
            lat, lon = local_to_geodetic(x, y)
            status = T['sensor_msgs/msg/NavSatStatus'](status=-1 if no_fix else 0, service=1)
            msg = T['sensor_msgs/msg/NavSatFix'](
                header=header, status=status, latitude=lat, longitude=lon, altitude=400.0,
                position_covariance=np.zeros(9), position_covariance_type=0)
        out.append((topic, msgtype, t, msg))
    return out
