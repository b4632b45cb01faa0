"""
Recorded runs read from a bag, without rclpy: rosbag2 (MCAP or sqlite3) and ROS 1 bags.

:func:`read_run` opens a bag with the ``rosbags`` library and returns a
:class:`RecordedRun`: the wheel angles of ``joint_states``, the gyro of ``imu/data`` or
``imu/data_raw``, ``ground_truth/odom`` and the ``odom`` / ``odom/<mode>`` estimates, each
in the order the bag holds them (receive time), with what was odd about the bag in
``notes``. A bag that cannot be used raises :class:`BagError` with a message for the user
(no traceback): not a bag, no ``joint_states``, another message type on it, no usable
sample. Topics match by name with or without a leading slash or a namespace.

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

JOINT_STATE = 'sensor_msgs/msg/JointState'
IMU = 'sensor_msgs/msg/Imu'
ODOMETRY = 'nav_msgs/msg/Odometry'

#: The topics a replay reads, by role (names relative; ``odom/*`` by prefix).
WHEEL_TOPIC = 'joint_states'
ANGLE_TOPIC = 'imu/data'
RATE_TOPIC = 'imu/data_raw'
TRUTH_TOPIC = 'ground_truth/odom'
ODOM_TOPIC = 'odom'


class BagError(Exception):
    """A bag that cannot be replayed; the text says why, for the user."""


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
             right_joint: str = 'right_wheel_joint', gyro_input: str = 'angle'
             ) -> RecordedRun:
    """
    Read the wheels, the gyro, the ground truth and the live odometry of a bag.

    ``gyro_input`` chooses the gyro topic as ekf_node does (``'angle'``: ``imu/data``,
    ``'rate'``: ``imu/data_raw``); when that topic is missing the other one is used, with
    a note. Raises :class:`BagError` when the bag cannot be replayed.
    """
    with tempfile.TemporaryDirectory(prefix='navkf_bag_') as scratch:
        reader, storage, note = _open_reader(Path(path), Path(scratch))
        try:
            run = _read(reader, path, storage, left_joint, right_joint, gyro_input)
        finally:
            reader.close()
    if note:
        run.notes.insert(0, note)
    return run


def _read(reader: Any, path: str, storage: str, left_joint: str, right_joint: str,
          gyro_input: str) -> RecordedRun:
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

    wheel_conns = typed(WHEEL_TOPIC, JOINT_STATE, required=True)
    # 'auto' as ekf_node: imu/data when the bag holds it (gyro_input.GyroInputChooser).
    first, second = (RATE_TOPIC, ANGLE_TOPIC) if gyro_input == 'rate' else \
        (ANGLE_TOPIC, RATE_TOPIC)
    gyro_conns = typed(first, IMU, required=False)
    if gyro_conns:
        run.gyro_topic = first
    else:
        gyro_conns = typed(second, IMU, required=False)
        if gyro_conns:
            run.gyro_topic = second
            run.notes.append(f'no {first} in the bag: the gyro is read from {second}')
        else:
            run.notes.append(f'no IMU on {ANGLE_TOPIC} or {RATE_TOPIC}: the gyro-aided '
                             'estimators run on the encoders alone')
    truth_conns = typed(TRUTH_TOPIC, ODOMETRY, required=False)
    odom_conns = [c for c in reader.connections
                  if c.msgtype == ODOMETRY and (_matches(c.topic, ODOM_TOPIC)
                                                or '/odom/' in '/' + _relative(c.topic))
                  and not _matches(c.topic, TRUTH_TOPIC)]

    role: Dict[int, str] = {}
    for c in wheel_conns:
        role[c.id] = 'wheels'
    for c in gyro_conns:
        role[c.id] = 'gyro'
    for c in truth_conns:
        role[c.id] = 'truth'
    for c in odom_conns:
        role[c.id] = 'odom:' + _odom_key(c.topic)

    counts = {'missing_joints': 0, 'undecodable': 0, 'not_finite': 0}
    seen_names: List[str] = []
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
                if not seen_names:
                    seen_names = names
                continue
            run.wheels.append(WheelSample(_stamp_s(msg.header), recv_s, left, right))
        elif kind == 'gyro':
            yaw = None
            o = msg.orientation
            if has_orientation((o.x, o.y, o.z, o.w), msg.orientation_covariance[0]):
                yaw = _yaw(o)
            run.gyro.append(GyroSample(_stamp_s(msg.header), recv_s, yaw,
                                       float(msg.angular_velocity.z)))
        else:
            pose = msg.pose.pose
            sample = PoseSample(_stamp_s(msg.header), recv_s, pose.position.x,
                                pose.position.y, _yaw(pose.orientation))
            if kind == 'truth':
                run.truth.append(sample)
            else:
                run.odometry.setdefault(kind[5:], []).append(sample)
    if counts['undecodable']:
        run.notes.append(f"{counts['undecodable']} message(s) could not be decoded "
                         '(damaged bytes?): skipped')
    if counts['missing_joints']:
        run.notes.append(f"{counts['missing_joints']} joint_states message(s) without "
                         f"positions of '{left_joint}' and '{right_joint}' (names seen: "
                         f'{seen_names}): skipped')
    if not run.wheels:
        raise BagError(f"{path}: no joint_states message with positions of '{left_joint}' "
                       f"and '{right_joint}' (names seen: {seen_names}); set "
                       'left_wheel_joint / right_wheel_joint in --params')
    return run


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
