"""
Recorded runs read from a bag, without rclpy: rosbag2 (MCAP or sqlite3) and ROS 1 bags.

:func:`read_run` opens a bag with the ``rosbags`` library and returns a
:class:`RecordedRun`: the wheel angles of ``joint_states``, the gyro of ``imu/data`` or
``imu/data_raw``, ``ground_truth/odom``, the ``odom`` / ``odom/<mode>`` estimates (with
their frames) and, when asked for, a position reference track, each in the order the
bag holds them (receive time), with what was odd about the bag in ``notes``. A bag that
cannot be used raises :class:`BagError` with a message for the user (no traceback): not
a bag, no ``joint_states``, another message type on it, no usable sample. Topics match by
name with or without a leading slash or a namespace.

Anyone's robot: the wheel and IMU topics may be named (``wheel_topic``, ``imu_topic``);
without a name, the only JointState (or Imu) topic of the bag is taken when the usual
names are absent. The wheel joints may be found from the bag (``find_joints``): the
``continuous`` wheel joints of ``/robot_description`` (:mod:`navkf_ros.core.urdf_wheels`),
else the message's names when there are two, or one with ``left`` and one with ``right``.
A topic named that is not in the bag, or a choice the bag leaves open, raises
:class:`BagTopicError` listing the candidates.

A rosbag2 directory whose recorder was killed (no ``metadata.yaml``, or an MCAP file
without its summary) is read through a repaired copy (:func:`recover_bag`): the
messages up to the crash, less the recorder's last unflushed chunk.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
from pathlib import Path
import shutil
import tempfile
from typing import Any, Dict, List, Optional, Tuple

from navkf_ros.core.estimators.gyro_input import has_orientation
from navkf_ros.core.track_score import geodetic_to_local
from navkf_ros.core.urdf_wheels import UrdfWheels, wheels_from_urdf

JOINT_STATE = 'sensor_msgs/msg/JointState'
IMU = 'sensor_msgs/msg/Imu'
ODOMETRY = 'nav_msgs/msg/Odometry'
STRING = 'std_msgs/msg/String'
NAVSATFIX = 'sensor_msgs/msg/NavSatFix'
#: The message types a position reference may have (``--reference TOPIC``).
REFERENCE_TYPES = (ODOMETRY, 'geometry_msgs/msg/PoseStamped',
                   'geometry_msgs/msg/PoseWithCovarianceStamped',
                   'geometry_msgs/msg/PointStamped', NAVSATFIX)

#: The topics a replay reads, by role (names relative; ``odom/*`` by prefix).
WHEEL_TOPIC = 'joint_states'
ANGLE_TOPIC = 'imu/data'
RATE_TOPIC = 'imu/data_raw'
TRUTH_TOPIC = 'ground_truth/odom'
ODOM_TOPIC = 'odom'
DESCRIPTION_TOPIC = 'robot_description'


class BagError(Exception):
    """A bag that cannot be replayed; the text says why, for the user."""


class BagTopicError(BagError):
    """A topic or joint named that the bag does not have, or an open choice (candidates)."""


@dataclass(frozen=True)
class WheelSample:
    """Cumulative wheel angles [rad] stamped ``t_s``, received at ``recv_s`` (bag time)."""

    t_s: float
    recv_s: float
    left_rad: float
    right_rad: float


@dataclass(frozen=True)
class GyroSample:
    """The gyro at ``t_s``: its integrated yaw (None without orientation) and its rate."""

    t_s: float
    recv_s: float
    yaw_rad: Optional[float]
    rate_rad_s: float


@dataclass(frozen=True)
class PoseSample:
    """A planar pose from an Odometry message stamped ``t_s``, received at ``recv_s``."""

    t_s: float
    recv_s: float
    x_m: float
    y_m: float
    yaw_rad: float


@dataclass
class RecordedRun:
    """What a replay needs from a bag (see the module docstring)."""

    path: str
    storage: str
    topics: Dict[str, Tuple[str, int]]
    wheels: List[WheelSample] = field(default_factory=list)
    gyro: List[GyroSample] = field(default_factory=list)
    gyro_topic: Optional[str] = None
    truth: List[PoseSample] = field(default_factory=list)
    odometry: Dict[str, List[PoseSample]] = field(default_factory=dict)
    notes: List[str] = field(default_factory=list)
    wheel_topic: str = WHEEL_TOPIC
    joints: Tuple[str, str] = ('left_wheel_joint', 'right_wheel_joint')
    #: Where the joint names came from (``'params'``, ``'/robot_description'``, ...).
    joints_source: str = 'params'
    #: The URDF's wheels when the bag holds ``/robot_description``, else None.
    urdf: Optional[UrdfWheels] = None
    #: ``(frame_id, child_frame_id)`` of each odometry key's first message.
    odom_frames: Dict[str, Tuple[str, str]] = field(default_factory=dict)
    #: The position reference ``(t_s, x_m, y_m)`` read from ``reference_topic``.
    reference: List[Tuple[float, float, float]] = field(default_factory=list)
    reference_topic: Optional[str] = None
    #: Reference messages that gave no position (NavSatFix without a fix, NaN).
    reference_rejected: int = 0
    #: The joint names of the first wheel message without the wheel joints.
    seen_names: List[str] = field(default_factory=list)


def _relative(topic: str) -> str:
    return topic.lstrip('/')


def _matches(topic: str, name: str) -> bool:
    rel = _relative(topic)
    return rel == name or rel.endswith('/' + name)


def _yaw(q: Any) -> float:
    """Yaw of a quaternion message (NaN when it is not a rotation)."""
    from navkf_ros.core.kinematics import yaw_from_quaternion
    try:
        return yaw_from_quaternion(q.x, q.y, q.z, q.w)
    except ValueError:
        return math.nan


def _stamp_s(header: Any) -> float:
    return header.stamp.sec + 1e-9 * header.stamp.nanosec


def _open_reader(path: Path, scratch: Path) -> Tuple[Any, str, Optional[str]]:
    from rosbags.highlevel import AnyReader, AnyReaderError
    from rosbags.typesys import get_typestore, Stores

    if not path.exists():
        raise BagError(f'{path}: no such file or directory')
    if path.is_file() and path.suffix in ('.mcap', '.db3'):
        path = path.parent   # a rosbag2 is the directory around its storage file
    note = None
    if path.is_dir():
        storage = 'mcap' if list(path.glob('*.mcap')) else 'sqlite3'
        if needs_recovery(path):
            path, note = recover_bag(path, scratch)
    else:
        storage = 'rosbag1'
    try:
        reader = AnyReader([path], default_typestore=get_typestore(Stores.ROS2_JAZZY))
        reader.open()
    except (AnyReaderError, OSError, ValueError, KeyError) as exc:
        raise BagError(f'{path}: not a readable rosbag2 (MCAP or sqlite3) or ROS 1 bag: '
                       f'{exc}') from None
    return reader, storage, note


def read_run(path: str, left_joint: str = 'left_wheel_joint',
             right_joint: str = 'right_wheel_joint', gyro_input: str = 'angle',
             wheel_topic: Optional[str] = None, imu_topic: Optional[str] = None,
             find_joints: bool = False, reference_topic: Optional[str] = None
             ) -> RecordedRun:
    """
    Read the wheels, the gyro, the ground truth and the live odometry of a bag.

    ``gyro_input`` chooses the gyro topic as ekf_node does (``'angle'``: ``imu/data``,
    ``'rate'``: ``imu/data_raw``); when that topic is missing the other one is used, with
    a note, and when neither is there the bag's only Imu topic. ``imu_topic`` and
    ``wheel_topic`` name the topics instead; ``find_joints`` lets the bag name the
    joints when ``left_joint`` / ``right_joint`` are not in it; ``reference_topic``
    reads a position reference (:data:`REFERENCE_TYPES`). Raises :class:`BagError` when
    the bag cannot be replayed, :class:`BagTopicError` for a name it does not have.
    """
    with tempfile.TemporaryDirectory(prefix='navkf_bag_') as scratch:
        reader, storage, note = _open_reader(Path(path), Path(scratch))
        try:
            run = _read(reader, path, storage, (left_joint, right_joint), gyro_input,
                        wheel_topic, imu_topic, find_joints, reference_topic)
        finally:
            reader.close()
    if note:
        run.notes.insert(0, note)
    return run


def _listing(topics: Dict[str, Tuple[str, int]], types: Tuple[str, ...] = ()) -> str:
    found = [f'{t} ({ty}, {n} msg)' for t, (ty, n) in sorted(topics.items())
             if not types or ty in types]
    return ', '.join(found) or 'none'


def choose_joints(names: List[str], urdf: Optional[UrdfWheels]
                  ) -> Optional[Tuple[str, str, str]]:
    """
    Return ``(left, right, source)``: the wheel joints a JointState's names leave no doubt on.

    The URDF's wheel joints when both are in the message; else the one name with
    ``left`` and the one with ``right``; else None (two names alone do not say which
    side is which: a swap would mirror every turn).
    """
    if urdf is not None and urdf.left_joint in names and urdf.right_joint in names:
        return urdf.left_joint, urdf.right_joint, '/robot_description (continuous joints)'
    left = [n for n in names if 'left' in n.lower()]
    right = [n for n in names if 'right' in n.lower()]
    if len(left) == 1 and len(right) == 1 and left[0] != right[0]:
        return left[0], right[0], 'the joint_states names (left / right)'
    return None


def _read(reader: Any, path: str, storage: str, joints: Tuple[str, str], gyro_input: str,
          wheel_topic: Optional[str], imu_topic: Optional[str], find_joints: bool,
          reference_topic: Optional[str]) -> RecordedRun:
    topics: Dict[str, Tuple[str, int]] = {}
    for conn in reader.connections:
        old = topics.get(conn.topic)
        count = conn.msgcount + (old[1] if old else 0)
        types = conn.msgtype if old is None or old[0] == conn.msgtype else \
            f'{old[0]}, {conn.msgtype}'
        topics[conn.topic] = (types, count)
    run = RecordedRun(path, storage, topics)

    def typed(name: str, msgtype: str, required: bool) -> List[Any]:
        conns = [c for c in reader.connections if _matches(c.topic, name)]
        good = [c for c in conns if c.msgtype == msgtype]
        for c in conns:
            if c.msgtype != msgtype:
                run.notes.append(f'{c.topic} carries {c.msgtype}, not {msgtype}: ignored')
        if required and not good:
            found = ', '.join(f'{t} ({ty})' for t, (ty, _) in sorted(topics.items())) or \
                'no topics at all'
            what = f'no {msgtype} on {name}' if not conns else \
                f'{name} carries {conns[0].msgtype}, not {msgtype}'
            raise BagError(f'{path}: {what}: nothing to replay (the bag has {found})')
        return good

    def named(name: str, msgtypes: Tuple[str, ...], option: str) -> List[Any]:
        """Return the connections of a topic the user named: exactly, else by suffix."""
        exact = [c for c in reader.connections
                 if _relative(c.topic) == _relative(name)]
        conns = exact or [c for c in reader.connections if _matches(c.topic, name)]
        if len({c.topic for c in conns}) > 1:
            raise BagTopicError(f'{path}: {option} {name} matches several topics: '
                                f'{sorted({c.topic for c in conns})}; give the full name')
        good = [c for c in conns if c.msgtype in msgtypes]
        if not good:
            what = 'is not in the bag' if not conns else \
                f'carries {conns[0].msgtype}, not {" or ".join(msgtypes)}'
            raise BagTopicError(f'{path}: {option} {name} {what}; candidates: '
                                f'{_listing(topics, msgtypes)}')
        return good

    def only(msgtype: str, option: str, usual: str) -> List[Any]:
        """Return the bag's one topic of a type when the usual name is absent (else [])."""
        conns = [c for c in reader.connections if c.msgtype == msgtype]
        found = sorted({c.topic for c in conns})
        if len(found) > 1:
            raise BagTopicError(f'{path}: no {usual}, and several {msgtype} topics: '
                                f'{_listing(topics, (msgtype,))}; choose one with {option}')
        return conns

    if wheel_topic:
        wheel_conns = named(wheel_topic, (JOINT_STATE,), '--joint-states')
    elif not any(_matches(c.topic, WHEEL_TOPIC) for c in reader.connections) \
            and only(JOINT_STATE, '--joint-states', WHEEL_TOPIC):
        wheel_conns = only(JOINT_STATE, '--joint-states', WHEEL_TOPIC)
        run.notes.append(f'no {WHEEL_TOPIC} in the bag: the wheels are read from '
                         f'{wheel_conns[0].topic}, its only JointState topic')
    else:
        wheel_conns = typed(WHEEL_TOPIC, JOINT_STATE, required=True)
    run.wheel_topic = _relative(wheel_conns[0].topic)

    if imu_topic:
        gyro_conns = named(imu_topic, (IMU,), '--imu')
        run.gyro_topic = _relative(gyro_conns[0].topic)
    else:
        gyro_conns = _usual_imu(run, typed, gyro_input)
        if not gyro_conns:
            gyro_conns = only(IMU, '--imu', f'{ANGLE_TOPIC} or {RATE_TOPIC}')
            if gyro_conns:
                run.gyro_topic = _relative(gyro_conns[0].topic)
                run.notes.append(f'no {ANGLE_TOPIC} or {RATE_TOPIC} in the bag: the gyro is '
                                 f'read from {gyro_conns[0].topic}, its only Imu topic '
                                 '(--imu to choose another)')
            else:
                run.notes.append(f'no IMU on {ANGLE_TOPIC} or {RATE_TOPIC}: the gyro-aided '
                                 'estimators run on the encoders alone')
    ref_conns = named(reference_topic, REFERENCE_TYPES, '--reference') \
        if reference_topic else []
    run.reference_topic = ref_conns[0].topic if ref_conns else None
    truth_conns = typed(TRUTH_TOPIC, ODOMETRY, required=False)
    odom_conns = [c for c in reader.connections
                  if c.msgtype == ODOMETRY and (_matches(c.topic, ODOM_TOPIC)
                                                or '/odom/' in '/' + _relative(c.topic))
                  and not _matches(c.topic, TRUTH_TOPIC) and c not in ref_conns]
    _describe_robot(reader, run)
    if find_joints:
        run.joints, run.joints_source = _find_joints(reader, run, wheel_conns, joints)
    else:
        run.joints = joints

    role: Dict[int, str] = {}
    for c in wheel_conns:
        role[c.id] = 'wheels'
    for c in gyro_conns:
        role[c.id] = 'gyro'
    for c in truth_conns:
        role[c.id] = 'truth'
    for c in odom_conns:
        role[c.id] = 'odom:' + _odom_key(c.topic)
    for c in ref_conns:
        role[c.id] = 'reference'
    _read_messages(reader, run, role)
    left_joint, right_joint = run.joints
    if not run.wheels:
        raise BagError(f'{path}: no {run.wheel_topic} message with positions of '
                       f"'{left_joint}' and '{right_joint}' (names seen: "
                       f'{run.seen_names}); set left_wheel_joint / right_wheel_joint in '
                       '--params')
    return run


def _usual_imu(run: RecordedRun, typed: Any, gyro_input: str) -> List[Any]:
    # 'auto' as ekf_node: imu/data when the bag holds it (gyro_input.GyroInputChooser).
    first, second = (RATE_TOPIC, ANGLE_TOPIC) if gyro_input == 'rate' else \
        (ANGLE_TOPIC, RATE_TOPIC)
    gyro_conns = typed(first, IMU, required=False)
    if gyro_conns:
        run.gyro_topic = first
        return gyro_conns
    gyro_conns = typed(second, IMU, required=False)
    if gyro_conns:
        run.gyro_topic = second
        run.notes.append(f'no {first} in the bag: the gyro is read from {second}')
    return gyro_conns


def _describe_robot(reader: Any, run: RecordedRun) -> None:
    """Read the last ``robot_description`` String of the bag into ``run.urdf``."""
    conns = [c for c in reader.connections
             if _matches(c.topic, DESCRIPTION_TOPIC) and c.msgtype == STRING]
    text = None
    for conn, _, raw in reader.messages(connections=conns):
        try:
            text = reader.deserialize(raw, conn.msgtype).data
        except Exception:   # noqa: B902 - rosbags raises several types for bad bytes
            continue
    if text is not None:
        run.urdf = wheels_from_urdf(text)


def _find_joints(reader: Any, run: RecordedRun, wheel_conns: List[Any],
                 joints: Tuple[str, str]) -> Tuple[Tuple[str, str], str]:
    """Return the wheel joints: the given ones when the bag has them, else the bag's."""
    names: List[str] = []
    for conn, _, raw in reader.messages(connections=wheel_conns):
        try:
            names = list(reader.deserialize(raw, conn.msgtype).name)
        except Exception:   # noqa: B902 - rosbags raises several types for bad bytes
            continue
        if names:
            break
    if all(j in names for j in joints):
        return joints, 'params'
    chosen = choose_joints(names, run.urdf)
    if chosen is None:
        urdf = '' if run.urdf is None else '; /robot_description: ' + (
            '; '.join(run.urdf.problems) or 'its joints are not in the message')
        raise BagTopicError(
            f'{run.path}: which joints are the wheels? {run.wheel_topic} names {names}, '
            f"not '{joints[0]}' / '{joints[1]}'{urdf}; set left_wheel_joint / "
            'right_wheel_joint in --params')
    left, right, source = chosen
    run.notes.append(f"wheel joints '{left}' (left) and '{right}' (right), from {source}")
    return (left, right), source


def _reference_xy(msg: Any, msgtype: str) -> Optional[Tuple[float, float]]:
    if msgtype == NAVSATFIX:
        if msg.status.status < 0 or not (math.isfinite(msg.latitude)
                                         and math.isfinite(msg.longitude)):
            return None
        return msg.latitude, msg.longitude
    if msgtype == 'geometry_msgs/msg/PointStamped':
        p = msg.point
    elif msgtype == 'geometry_msgs/msg/PoseStamped':
        p = msg.pose.position
    else:   # Odometry, PoseWithCovarianceStamped
        p = msg.pose.pose.position
    if not (math.isfinite(p.x) and math.isfinite(p.y)):
        return None
    return p.x, p.y


def _read_messages(reader: Any, run: RecordedRun, role: Dict[int, str]) -> None:
    left_joint, right_joint = run.joints
    counts = {'missing_joints': 0, 'undecodable': 0, 'not_finite': 0}
    run.seen_names = []
    fix0: Optional[Tuple[float, float]] = None
    wanted = [c for c in reader.connections if c.id in role]
    for conn, t_ns, raw in reader.messages(connections=wanted):
        kind = role[conn.id]
        try:
            msg = reader.deserialize(raw, conn.msgtype)
        except Exception:   # noqa: B902 - rosbags raises several types for bad bytes
            counts['undecodable'] += 1
            continue
        recv_s = t_ns * 1e-9
        if kind == 'wheels':
            names = list(msg.name)
            try:
                left = float(msg.position[names.index(left_joint)])
                right = float(msg.position[names.index(right_joint)])
            except (ValueError, IndexError):
                counts['missing_joints'] += 1
                if not run.seen_names:
                    run.seen_names = names
                continue
            run.wheels.append(WheelSample(_stamp_s(msg.header), recv_s, left, right))
        elif kind == 'gyro':
            yaw = None
            o = msg.orientation
            if has_orientation((o.x, o.y, o.z, o.w), msg.orientation_covariance[0]):
                yaw = _yaw(o)
            run.gyro.append(GyroSample(_stamp_s(msg.header), recv_s, yaw,
                                       float(msg.angular_velocity.z)))
        elif kind == 'reference':
            xy = _reference_xy(msg, conn.msgtype)
            if xy is None:
                run.reference_rejected += 1
                continue
            if conn.msgtype == NAVSATFIX:
                fix0 = fix0 or xy
                xy = geodetic_to_local(xy[0], xy[1], fix0[0], fix0[1])
            run.reference.append((_stamp_s(msg.header), xy[0], xy[1]))
        else:
            pose = msg.pose.pose
            sample = PoseSample(_stamp_s(msg.header), recv_s, pose.position.x,
                                pose.position.y, _yaw(pose.orientation))
            if kind == 'truth':
                run.truth.append(sample)
            else:
                run.odom_frames.setdefault(kind[5:], (msg.header.frame_id,
                                                      msg.child_frame_id))
                run.odometry.setdefault(kind[5:], []).append(sample)
    if counts['undecodable']:
        run.notes.append(f"{counts['undecodable']} message(s) could not be decoded "
                         '(damaged bytes?): skipped')
    if counts['missing_joints']:
        run.notes.append(f"{counts['missing_joints']} {run.wheel_topic} message(s) without "
                         f"positions of '{left_joint}' and '{right_joint}' (names seen: "
                         f'{run.seen_names}): skipped')
    run.reference.sort(key=lambda p: p[0])


def _odom_key(topic: str) -> str:
    """``'odom'`` for the primary estimate, the mode name for ``odom/<mode>``."""
    rel = '/' + _relative(topic)
    head, sep, tail = rel.rpartition('/odom/')
    return tail if sep else ODOM_TOPIC


# --------------------------------------------------------------------- crash recovery

def flush_writer(writer: Any) -> None:
    """
    Put what a rosbags rosbag2 ``Writer`` holds on disk, so a crash loses nothing before.

    rosbags has no public flush: the MCAP storage's open chunk is closed (the reader of a
    cut file finds every closed chunk) and the file flushed; the sqlite3 storage commits.
    """
    storage = writer.storage
    if hasattr(storage, 'close_chunk'):
        if storage.chunk.bio.tell():
            storage.close_chunk()
        storage.bio.flush()
    elif hasattr(storage, 'conn'):
        storage.conn.commit()


_MCAP_MAGIC = b'\x89MCAP0\r\n'
_OP_FOOTER = 0x02
_OP_DATA_END = 0x0F
_OP_CHUNK = 0x06


def needs_recovery(path: Path) -> bool:
    """Tell whether a rosbag2 directory lacks ``metadata.yaml`` or an MCAP footer."""
    if not (path / 'metadata.yaml').exists():
        return bool(list(path.glob('*.mcap')) or list(path.glob('*.db3')))
    for mcap in path.glob('*.mcap'):
        with open(mcap, 'rb') as fh:
            fh.seek(0, 2)
            if fh.tell() < 45:
                return True
            fh.seek(-37, 2)
            tail = fh.read()
        if tail[0] != _OP_FOOTER or not tail.endswith(_MCAP_MAGIC):
            return True
    return False


def recover_bag(path: Path, scratch: Path) -> Tuple[Path, str]:
    """
    Make a readable copy in ``scratch`` of a bag left by a killed recorder.

    Returns the copy's directory and a note saying what was lost. Two things are
    missing after a crash: ``metadata.yaml`` (written at close) and, in MCAP, the file's
    summary and footer. The MCAP copy is cut after its last complete chunk and closed
    with an empty summary (the reader then scans the chunks); the metadata is rebuilt
    from the storage. What was in the recorder's open chunk (since its last flush) is
    lost; an sqlite3 bag keeps every committed row. The bag itself is not changed.
    """
    copy = scratch / path.name
    copy.mkdir()
    notes = []
    mcaps = []
    for mcap in sorted(path.glob('*.mcap')):
        target = copy / mcap.name
        shutil.copyfile(mcap, target)
        cut = _close_mcap(target)
        if cut is not None:
            notes.append(f'{mcap.name} was not closed (recorder killed?): read up to its '
                         "last complete chunk (the recorder's last flush); what arrived "
                         'after it is lost' + (f' ({cut} byte(s) cut)' if cut else ''))
        mcaps.append(target)
    dbs = []
    for db in sorted(path.glob('*.db3*')):
        shutil.copyfile(db, copy / db.name)
        if db.suffix == '.db3':
            dbs.append(copy / db.name)
    meta = path / 'metadata.yaml'
    if meta.exists():
        shutil.copyfile(meta, copy / meta.name)
    else:
        _write_metadata(copy, mcaps, dbs)
        notes.append('metadata.yaml was missing (recorder killed?): rebuilt from the '
                     'storage file')
    return copy, '; '.join(notes)


def _close_mcap(mcap: Path) -> Optional[int]:
    """Close an MCAP file without footer in place; return the bytes cut, or None."""
    data = mcap.read_bytes()
    if len(data) >= 45 and data.endswith(_MCAP_MAGIC) and data[-37] == _OP_FOOTER:
        return None
    pos = 8
    end_of_good = None
    while pos + 9 <= len(data):
        op = data[pos]
        length = int.from_bytes(data[pos + 1:pos + 9], 'little')
        nxt = pos + 9 + length
        if nxt > len(data):
            break
        if op in (_OP_CHUNK, 0x07):   # a chunk and its message indexes
            end_of_good = nxt
        pos = nxt
    if end_of_good is None:
        raise BagError(f'{mcap.name}: not an MCAP file, or cut before its first chunk (the '
                       'recorder was killed before its first flush): nothing to read')
    tail = bytes([_OP_DATA_END]) + (4).to_bytes(8, 'little') + (0).to_bytes(4, 'little')
    footer = bytes([_OP_FOOTER]) + (20).to_bytes(8, 'little') + bytes(20) + _MCAP_MAGIC
    with open(mcap, 'r+b') as fh:
        fh.seek(end_of_good)
        fh.write(tail + footer)
        fh.truncate()
    return len(data) - end_of_good


def _write_metadata(path: Path, mcaps: List[Path], dbs: List[Path]) -> None:
    """Write a rosbag2 ``metadata.yaml`` from what the storage files hold."""
    import yaml

    topics: List[Dict[str, Any]] = []
    count = 0
    start_ns, end_ns = 2 ** 63 - 1, 0
    storage = 'mcap' if mcaps else 'sqlite3'
    if mcaps:
        from rosbags.rosbag2.storage_mcap import McapReader
        for f in mcaps:
            r = McapReader(f)
            r.open()
            try:
                for conn in r.connections:
                    topics.append(_topic_meta(conn))
                    count += conn.msgcount
                start_ns = min(start_ns, r.metadata.start_time)
                end_ns = max(end_ns, r.metadata.end_time)
            finally:
                r.close()
    else:
        import sqlite3
        for f in dbs:
            with sqlite3.connect(f'file:{f}?mode=ro', uri=True) as db:
                for tid, name, typ, fmt, qos in db.execute(
                        'SELECT id, name, type, serialization_format, '
                        'offered_qos_profiles FROM topics'):
                    n = db.execute('SELECT COUNT(*) FROM messages WHERE topic_id = ?',
                                   (tid,)).fetchone()[0]
                    topics.append({'topic_metadata': {
                        'name': name, 'type': typ, 'serialization_format': fmt,
                        'offered_qos_profiles': qos or '', 'type_description_hash': ''},
                        'message_count': n})
                    count += n
                lo, hi = db.execute('SELECT MIN(timestamp), MAX(timestamp) '
                                    'FROM messages').fetchone()
                if lo is not None:
                    start_ns, end_ns = min(start_ns, lo), max(end_ns, hi)
    if count == 0:
        start_ns = end_ns = 0
    files = mcaps or dbs
    info = {'rosbag2_bagfile_information': {
        'version': 8, 'storage_identifier': storage,
        'relative_file_paths': [f.name for f in files],
        'duration': {'nanoseconds': max(0, end_ns - start_ns)},
        'starting_time': {'nanoseconds_since_epoch': start_ns},
        'message_count': count, 'topics_with_message_count': topics,
        'compression_format': '', 'compression_mode': '',
        'files': [{'path': f.name, 'starting_time': {'nanoseconds_since_epoch': start_ns},
                   'duration': {'nanoseconds': max(0, end_ns - start_ns)},
                   'message_count': count} for f in files],
        'custom_data': {}, 'ros_distro': 'jazzy'}}
    (path / 'metadata.yaml').write_text(yaml.safe_dump(info, sort_keys=False))


def _topic_meta(conn: Any) -> Dict[str, Any]:
    # The reader pairs metadata and storage topics by name, type and QoS: keep the QoS.
    from rosbags.rosbag2.metadata import dump_qos_v8
    return {'topic_metadata': {
        'name': conn.topic, 'type': conn.msgtype,
        'serialization_format': getattr(conn.ext, 'serialization_format', 'cdr'),
        'offered_qos_profiles': dump_qos_v8(list(conn.ext.offered_qos_profiles)),
        'type_description_hash': conn.digest or ''},
        'message_count': conn.msgcount}
