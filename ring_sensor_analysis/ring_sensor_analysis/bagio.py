"""ROS-free rosbag2 (MCAP) input/output for the ring-sensor project, built on ``rosbags``.

* :func:`make_typestore` -- a ROS 2 Jazzy typestore with the ``ring_sensor_msgs`` types
  registered from their ``.msg`` files (found through the ament index,
  ``<prefix>/share/ring_sensor_msgs/msg/*.msg``, falling back to the source tree).
  Types of other packages that the Jazzy store lacks are loaded on demand the same way
  (:func:`ensure_type`).
* :class:`BagWriter` -- writes a rosbag2 bag (format version 9, MCAP storage, message
  definitions embedded, optional zstd chunk compression). It never overwrites an existing
  bag unless ``overwrite=True`` (:class:`BagExistsError` otherwise).
* :func:`read_messages` / :func:`bag_topics` -- read any rosbag2 bag with
  ``rosbags.highlevel.AnyReader``; custom types are registered from the definitions
  embedded in the bag itself, so reading needs neither ROS nor this workspace.

No rclpy here: this module is used by the recorder node, the experiment runners and the
figures command alike.
"""

from __future__ import annotations

import os
import pathlib
import shutil
from dataclasses import dataclass, field

import numpy as np
from rosbags.highlevel import AnyReader
from rosbags.interfaces import (Nodetype, Qos, QosDurability, QosHistory, QosLiveliness,
                                QosReliability, QosTime)
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.rosbag2.enums import CompressionFormat, CompressionMode
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

__all__ = ['BagError', 'BagExistsError', 'BagWriter', 'make_typestore', 'ensure_type',
           'msg_file', 'new_message', 'stamp_from_ns', 'ns_from_stamp', 'read_messages',
           'bag_topics', 'is_bag', 'qos_profile', 'PROJECT_PACKAGE', 'COMPRESSION_CHOICES']

PROJECT_PACKAGE = 'ring_sensor_msgs'
COMPRESSION_CHOICES = ('none', 'zstd')
_SOURCE_TREE = pathlib.Path(__file__).resolve().parents[2]   # /work/main (source layout)


class BagError(RuntimeError):
    """A bag cannot be written or read as asked (message names the bag and the reason)."""


class BagExistsError(BagError, FileExistsError):
    """The output bag exists and overwriting was not allowed."""


# --------------------------------------------------------------------------- types
def _share_dirs(package):
    """Candidate ``share/<package>`` directories: ament index first, then the source tree."""
    dirs = []
    try:
        from ament_index_python.packages import get_package_share_directory
        dirs.append(pathlib.Path(get_package_share_directory(package)))
    except Exception:      # no ament index / package not installed: fall back below
        pass
    for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        if prefix:
            dirs.append(pathlib.Path(prefix, 'share', package))
    dirs.append(_SOURCE_TREE / package)         # e.g. /work/main/ring_sensor_msgs
    return dirs


def msg_file(msgtype):
    """Path of the ``.msg`` file of ``pkg/msg/Type`` (ament index, then source tree) or None."""
    parts = msgtype.split('/')
    if len(parts) == 2:
        parts = [parts[0], 'msg', parts[1]]
    if len(parts) != 3 or parts[1] != 'msg':
        raise ValueError(f"msgtype must look like 'pkg/msg/Type', got {msgtype!r}")
    pkg, _, name = parts
    for share in _share_dirs(pkg):
        candidate = share / 'msg' / f'{name}.msg'
        if candidate.is_file():
            return candidate
    return None


def _project_msg_files():
    for share in _share_dirs(PROJECT_PACKAGE):
        files = sorted((share / 'msg').glob('*.msg'))
        if files:
            return files
    raise BagError(f'no .msg files of {PROJECT_PACKAGE} found: looked in '
                   + ', '.join(str(d / 'msg') for d in _share_dirs(PROJECT_PACKAGE))
                   + ' (source scripts/env.sh or run from the workspace)')


def ensure_type(typestore, msgtype, _seen=None):
    """Make sure ``msgtype`` (and every type it uses) is in ``typestore``.

    Missing types are loaded from their ``.msg`` file in the ament index. Returns True if
    the type is available afterwards, False if its definition cannot be found.
    """
    if msgtype in typestore.fielddefs:
        return True
    _seen = set() if _seen is None else _seen
    if msgtype in _seen:
        return True
    _seen.add(msgtype)
    path = msg_file(msgtype)
    if path is None:
        return False
    types = get_types_from_msg(path.read_text(), msgtype)
    for _, fields in types.values():
        for _, (kind, detail) in fields:
            ref = None
            if kind == Nodetype.NAME:
                ref = detail
            elif kind in (Nodetype.ARRAY, Nodetype.SEQUENCE) and detail[0][0] == Nodetype.NAME:
                ref = detail[0][1]
            if ref and ref not in typestore.fielddefs and ref not in types:
                if not ensure_type(typestore, ref, _seen):
                    return False
    typestore.register(types)
    return True


def make_typestore():
    """ROS 2 Jazzy typestore plus the ``ring_sensor_msgs`` types (from their .msg files)."""
    store = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    for path in _project_msg_files():
        types.update(get_types_from_msg(path.read_text(), f'{PROJECT_PACKAGE}/msg/{path.stem}'))
    store.register(types)
    return store


def _default_value(typestore, kind, detail):
    if kind == Nodetype.BASE:
        base = detail[0]
        if base == 'string':
            return ''
        if base == 'bool':
            return False
        if base in ('float32', 'float64'):
            return 0.0
        return 0
    if kind == Nodetype.NAME:
        return new_message(typestore, detail)
    if kind in (Nodetype.ARRAY, Nodetype.SEQUENCE):
        (sub_kind, sub_detail), length = detail
        n = length if kind == Nodetype.ARRAY else 0
        if sub_kind == Nodetype.BASE and sub_detail[0] not in ('string',):
            dtype = {'bool': np.bool_, 'byte': np.uint8, 'char': np.uint8, 'octet': np.uint8,
                     'float32': np.float32, 'float64': np.float64, 'int8': np.int8,
                     'uint8': np.uint8, 'int16': np.int16, 'uint16': np.uint16,
                     'int32': np.int32, 'uint32': np.uint32, 'int64': np.int64,
                     'uint64': np.uint64}[sub_detail[0]]
            return np.zeros(n, dtype=dtype)
        return [_default_value(typestore, sub_kind, sub_detail) for _ in range(n)]
    raise BagError(f'cannot build a default for field kind {kind!r}')


def new_message(typestore, msgtype, **fields):
    """Instance of ``msgtype`` with the given fields; every other field gets its zero value."""
    if msgtype not in typestore.fielddefs:
        raise BagError(f'unknown message type {msgtype!r} (not in the typestore)')
    _, fielddefs = typestore.fielddefs[msgtype]
    names = [name for name, _ in fielddefs]
    unknown = set(fields) - set(names)
    if unknown:
        raise BagError(f'{msgtype} has no field(s) {sorted(unknown)}; fields are {names}')
    values = {}
    for name, (kind, detail) in fielddefs:
        values[name] = fields[name] if name in fields else _default_value(typestore, kind, detail)
    return typestore.types[msgtype](**values)


def stamp_from_ns(typestore, t_ns):
    """``builtin_interfaces/msg/Time`` for a time in integer nanoseconds."""
    t_ns = int(t_ns)
    return typestore.types['builtin_interfaces/msg/Time'](sec=t_ns // 1_000_000_000,
                                                          nanosec=t_ns % 1_000_000_000)


def ns_from_stamp(stamp):
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def qos_profile(reliable=True, depth=10, transient_local=False):
    """A rosbags ``Qos`` (for the bag's offered_qos_profiles metadata)."""
    zero = QosTime(0, 0)
    return Qos(history=QosHistory.KEEP_LAST, depth=int(depth),
               reliability=QosReliability.RELIABLE if reliable else QosReliability.BEST_EFFORT,
               durability=(QosDurability.TRANSIENT_LOCAL if transient_local
                           else QosDurability.VOLATILE),
               deadline=zero, lifespan=zero,
               liveliness=QosLiveliness.AUTOMATIC, liveliness_lease_duration=zero,
               avoid_ros_namespace_conventions=False)


# --------------------------------------------------------------------------- writing
def is_bag(path):
    """True if ``path`` is a rosbag2 directory (metadata.yaml or a storage file in it)."""
    path = pathlib.Path(path)
    if not path.is_dir():
        return False
    return (path / 'metadata.yaml').is_file() or any(path.glob('*.mcap')) \
        or any(path.glob('*.db3'))


def _prepare_output(path, overwrite):
    path = pathlib.Path(path)
    if not path.exists() and not path.is_symlink():
        return path
    if not overwrite:
        raise BagExistsError(
            f'output bag {str(path)!r} exists already; not overwriting it '
            '(choose another output, delete it, or pass overwrite=True / --overwrite)')
    if path.is_dir() and (is_bag(path) or not any(path.iterdir())):
        shutil.rmtree(path)
        return path
    raise BagExistsError(
        f'output {str(path)!r} exists and is not a rosbag2 directory (no metadata.yaml or '
        '.mcap inside); refusing to delete it even with overwrite')


@dataclass
class _Topic:
    connection: object
    msgtype: str
    count: int = 0


@dataclass
class BagWriter:
    """rosbag2 writer: format version 9, MCAP storage, message definitions embedded.

    ``compression``: 'none' or 'zstd' (MCAP chunk compression; readers decompress
    transparently). Use as a context manager, or call :meth:`open` / :meth:`close`.
    Not thread-safe: call it from one thread (the recorder's writer thread).
    """

    path: object
    overwrite: bool = False
    compression: str = 'none'
    typestore: object = None
    custom_data: dict = field(default_factory=dict)

    def __post_init__(self):
        if self.compression not in COMPRESSION_CHOICES:
            raise ValueError(f'compression must be one of {COMPRESSION_CHOICES}, '
                             f'got {self.compression!r}')
        self.path = pathlib.Path(self.path)
        self.typestore = self.typestore or make_typestore()
        self._writer = None
        self._topics = {}

    # context manager
    def __enter__(self):
        self.open()
        return self

    def __exit__(self, exc_type, exc, tb):
        self.close()
        return False

    def open(self):
        path = _prepare_output(self.path, self.overwrite)
        if not path.parent.exists():
            path.parent.mkdir(parents=True, exist_ok=True)
        writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
        if self.compression == 'zstd':
            writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        for key, value in self.custom_data.items():
            writer.set_custom_data(str(key), str(value))
        writer.open()
        self._writer = writer
        return self

    @property
    def is_open(self):
        return self._writer is not None

    def add_topic(self, topic, msgtype, qos=None):
        """Register ``topic`` of ``msgtype`` (idempotent); ``qos``: rosbags Qos or list."""
        if self._writer is None:
            raise BagError(f'bag {self.path} is not open')
        known = self._topics.get(topic)
        if known is not None:
            if known.msgtype != msgtype:
                raise BagError(f'topic {topic!r} already recorded as {known.msgtype}, '
                               f'cannot add it again as {msgtype}')
            return known.connection
        if not ensure_type(self.typestore, msgtype):
            raise BagError(f'no definition for message type {msgtype!r} (not in ROS 2 Jazzy '
                           'and no .msg file in the ament index)')
        qos_list = [] if qos is None else (list(qos) if isinstance(qos, (list, tuple))
                                           and not isinstance(qos, Qos) else [qos])
        conn = self._writer.add_connection(topic, msgtype, typestore=self.typestore,
                                           offered_qos_profiles=qos_list)
        self._topics[topic] = _Topic(conn, msgtype)
        return conn

    def write_raw(self, topic, timestamp_ns, data):
        """Write one CDR-serialized message (bytes, as rclpy ``raw=True`` delivers it)."""
        entry = self._topics.get(topic)
        if entry is None:
            raise BagError(f'topic {topic!r} not added to bag {self.path} (call add_topic)')
        self._writer.write(entry.connection, int(timestamp_ns), data)
        entry.count += 1

    def write(self, topic, timestamp_ns, message, msgtype=None):
        """Serialize a rosbags message object and write it (adds the topic if needed)."""
        msgtype = msgtype or message.__msgtype__
        if topic not in self._topics:
            self.add_topic(topic, msgtype)
        self.write_raw(topic, timestamp_ns, self.typestore.serialize_cdr(message, msgtype))

    def counts(self):
        return {t: e.count for t, e in self._topics.items()}

    def close(self):
        """Finish the bag: flush the last chunk, write the MCAP summary and metadata.yaml."""
        if self._writer is not None:
            writer, self._writer = self._writer, None
            writer.close()

    def abort(self):
        if self._writer is not None:
            writer, self._writer = self._writer, None
            writer.abort()


# --------------------------------------------------------------------------- reading
def _reader(path):
    path = pathlib.Path(path)
    if not path.exists():
        raise FileNotFoundError(f'bag {str(path)!r} does not exist')
    if not is_bag(path):
        raise BagError(f'{str(path)!r} is not a rosbag2 directory (no metadata.yaml inside)')
    # Types come from the definitions embedded in the bag; Jazzy is only the fallback
    # for bags written without definitions.
    return AnyReader([path], default_typestore=get_typestore(Stores.ROS2_JAZZY))


def bag_topics(path):
    """``{topic: (msgtype, message_count)}`` of a bag."""
    with _reader(path) as reader:
        out = {}
        for conn in reader.connections:
            prev = out.get(conn.topic, (conn.msgtype, 0))
            out[conn.topic] = (conn.msgtype, prev[1] + conn.msgcount)
        return out


def read_messages(path, topics=None, msgtypes=None, raw=False):
    """Yield ``(topic, msgtype, log_time_ns, message)`` in log-time order.

    ``topics`` / ``msgtypes``: optional filters (iterables of names). With ``raw=True``
    the message is the CDR bytes (for rclpy ``deserialize_message``).
    """
    with _reader(path) as reader:
        conns = [c for c in reader.connections
                 if (topics is None or c.topic in topics)
                 and (msgtypes is None or c.msgtype in msgtypes)]
        if not conns:
            return
        for conn, timestamp, data in reader.messages(connections=conns):
            msg = bytes(data) if raw else reader.deserialize(data, conn.msgtype)
            yield conn.topic, conn.msgtype, timestamp, msg
