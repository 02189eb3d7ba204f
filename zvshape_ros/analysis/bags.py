"""Recording and reading rosbag2 bags (metadata.yaml + .mcap) without a ROS graph.

Writing and reading go through the PyPI `rosbags` library; an ``.mcap`` without
summary (its writer was killed) or truncated is recovered by a small sequential record
parser of our own. This module imports
numpy, rosbags, yaml and the standard library only, never rclpy: the analysis runs
on laptops without ROS.

- :func:`typestore` -- Jazzy types plus ``zvshape_interfaces`` (built once).
- :class:`BagRecorder` -- a new, never-overwriting bag; raw CDR writes, thread safe.
- :func:`open_bag`, :func:`list_topics`, :func:`read_messages` -- reading.
- :func:`load_run` -- the columnar loader the analysis uses (numpy arrays).
- :func:`find_gaps` -- gaps in a sample stream.

Errors are :class:`BagError` (:class:`BagWriteError` for a failed recording); partial
recoveries are :class:`BagWarning` objects in
``Bag.warnings`` / ``Run.warnings`` (and also emitted with :func:`warnings.warn`).
"""

from __future__ import annotations

import dataclasses
import errno
import functools
import math
import os
import re
import struct
import sys
import threading
import time
import warnings
import weakref
from pathlib import Path

import numpy as np
from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import ReaderError, StoragePlugin, Writer, WriterError
from rosbags.rosbag2.metadata import parse_qos
from rosbags.serde import SerdeError
from rosbags.typesys import Stores, get_types_from_idl, get_types_from_msg, get_typestore

__all__ = [
    "Bag", "BagError", "BagRecorder", "BagWarning", "BagWriteError", "Run", "find_gaps", "list_topics",
    "deserialize", "load_run", "open_bag", "qos_profile", "read_messages", "typestore",
]

IMU = "sensor_msgs/msg/Imu"
JOINT_STATE = "sensor_msgs/msg/JointState"
SETPOINT = "zvshape_interfaces/msg/Setpoint"
INTERFACE_PACKAGE = "zvshape_interfaces"
BAG_VERSION = 9  # rosbag2 metadata version of Jazzy


class BagError(Exception):
    """A bag cannot be written or read; the message names the file and topic."""


@dataclasses.dataclass(frozen=True)
class BagWarning:
    """Something was wrong with a bag but part of it could be read.

    Attributes
    ----------
    path : str
        The file concerned.
    message : str
        What happened, for a user.
    messages_recovered : int
        Messages read before the damage.
    bytes_recovered : int
        Bytes of the file up to the end of the last intact record.
    bytes_lost : int
        Bytes after that point.
    messages_expected : int or None
        Message count from metadata.yaml if there is one, else None (unknown).
    kind : str
        What was lost: ``"no_metadata"`` (a bag folder without metadata.yaml),
        ``"no_summary"`` (an MCAP that was never closed: whole chunks, no summary),
        ``"truncated"`` (an MCAP cut inside a record) or ``"damaged"`` (unparsable).
    """

    path: str
    message: str
    messages_recovered: int = 0
    bytes_recovered: int = 0
    bytes_lost: int = 0
    messages_expected: int | None = None
    kind: str = ""

    def __str__(self):
        return self.message


# ---------------------------------------------------------------------------- types

def _strip_comments(text):
    # rosidl drops comments also after string constants; rosbags' .msg parser keeps them
    # in the constant's value (ROS 1 rule), which would give MoveRequest.METHOD_ZV the
    # value "zv   # positive ZV ..." and put that into the schema embedded in the MCAP.
    return "\n".join(line.split("#", 1)[0].rstrip() for line in text.splitlines())


def interface_dirs():
    """Folders that may hold the ``zvshape_interfaces`` ``msg/`` definitions.

    Returns
    -------
    list of pathlib.Path
        In order of preference: ``share/zvshape_interfaces`` under ``sys.prefix`` and
        every ``AMENT_PREFIX_PATH`` entry, then the repository checkout next to this
        package. The installed definitions come first because they are what the running
        nodes serialise with; the checkout may be newer than the install.
    """
    prefixes = [sys.prefix] + [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    cands = [Path(p) / "share" / INTERFACE_PACKAGE for p in prefixes]
    cands.append(Path(__file__).resolve().parents[2] / INTERFACE_PACKAGE)
    return [c for c in dict.fromkeys(cands) if (c / "msg").is_dir()]


@functools.lru_cache(maxsize=None)
def typestore(interface_dir=None):
    """The rosbags typestore for Jazzy with ``zvshape_interfaces`` messages registered.

    Built once per process per argument (cached).

    Parameters
    ----------
    interface_dir : str or None
        Folder of the interface package (holding ``msg/*.msg``); None searches
        :func:`interface_dirs` and takes the first.

    Returns
    -------
    rosbags.typesys.store.Typestore

    Raises
    ------
    BagError
        If no interface definitions are found.
    """
    store = get_typestore(getattr(Stores, "ROS2_JAZZY", Stores.LATEST))
    dirs = [Path(interface_dir)] if interface_dir else interface_dirs()
    if not dirs or not list((dirs[0] / "msg").glob("*.msg")):
        raise BagError(f"no {INTERFACE_PACKAGE} .msg files found (looked in {dirs or interface_dirs()})")
    types = {}
    for f in sorted((dirs[0] / "msg").glob("*.msg")):
        types.update(get_types_from_msg(_strip_comments(f.read_text()), f"{INTERFACE_PACKAGE}/msg/{f.stem}"))
    store.register(types)
    return store


def deserialize(store, raw, msgtype):
    """``store.deserialize_cdr`` that tolerates trailing bytes after the message.

    Messages serialised by rmw_fastrtps (``rclpy.serialization.serialize_message``, and
    so what a node records) can be longer than their content: the buffer length is the
    estimate that counts 8-byte alignment even for empty float64 sequences, e.g. 4 bytes
    for a JointState with empty ``effort``, 12 for a JointTrajectory of 3 such points.
    rosbags' size check (at most 3 bytes) rejects them; like rmw, we ignore the rest.
    """
    try:
        return store.deserialize_cdr(raw, msgtype)
    except SerdeError as err:
        if "size mismatch" not in str(err) or raw[:2] != b"\0\1":
            raise
        md = store.get_msgdef(msgtype)
        return md.deserialize_cdr_le(raw[4:], 0, md.cls, store)[0]


def _to_dict(msg):
    """A rosbags message as nested dicts (numpy arrays kept, __msgtype__ dropped)."""
    if dataclasses.is_dataclass(msg):
        return {f.name: _to_dict(getattr(msg, f.name)) for f in dataclasses.fields(msg)}
    if isinstance(msg, list):
        return [_to_dict(x) for x in msg]
    return msg


# ---------------------------------------------------------------------------- QoS

_DEFAULT_QOS = Qos(QosHistory.KEEP_LAST, 10, QosReliability.RELIABLE, QosDurability.VOLATILE,
                   QosTime(0, 0), QosTime(0, 0), QosLiveliness.AUTOMATIC, QosTime(0, 0), False)


def qos_profile(qos=None):
    """Convert a QoS description to the rosbags ``Qos`` stored in the bag.

    Parameters
    ----------
    qos : None, rosbags Qos, dict, or rclpy.qos.QoSProfile-like
        None gives the rclpy default (keep last 10, reliable, volatile). A dict uses the
        rosbag2 v9 keys (``history: keep_last``, ``depth`` ...; missing keys default).
        Any object with the QoSProfile attributes (``history``, ``depth``, ``reliability``,
        ``durability``, ``deadline``, ...) is converted by enum value; rclpy's enum values
        equal rmw's, as do rosbags'.

    Returns
    -------
    rosbags.interfaces.Qos
    """
    if qos is None or isinstance(qos, Qos):
        return qos or _DEFAULT_QOS
    d = _DEFAULT_QOS._asdict()
    get = qos.get if isinstance(qos, dict) else (lambda k, dflt: getattr(qos, k, dflt))
    enums = {"history": QosHistory, "reliability": QosReliability,
             "durability": QosDurability, "liveliness": QosLiveliness}
    for key, default in d.items():
        v = get(key, default)
        if key in enums:
            v = enums[key][v.upper()] if isinstance(v, str) else enums[key](getattr(v, "value", v))
        elif isinstance(default, QosTime):
            if isinstance(v, dict):
                v = QosTime(int(v["sec"]), int(v["nsec"]))
            elif hasattr(v, "nanoseconds"):  # rclpy Duration
                v = QosTime(*divmod(int(v.nanoseconds), 1_000_000_000))
        d[key] = type(default)(v) if key in ("depth", "avoid_ros_namespace_conventions") else v
    return Qos(**d)


# ---------------------------------------------------------------------------- recording

def _label(name):
    return re.sub(r"[^A-Za-z0-9_.-]+", "-", str(name)).strip("-.") or "run"


#: seconds of messages a pending MCAP chunk may hold before it is written to the OS
FLUSH_INTERVAL = 0.25
#: rosbags' MCAP writer closes a chunk itself beyond this many bytes
ROSBAGS_CHUNK_BYTES = 2**20


class BagWriteError(BagError):
    """Writing a bag failed (disk full, I/O error): raised once, the recorder is then failed.

    Attributes
    ----------
    path : pathlib.Path
        The bag folder.
    os_error : OSError
        What the operating system said.
    """

    def __init__(self, message, path, os_error):
        super().__init__(message)
        self.path, self.os_error = path, os_error


def _write_error_text(path, err):
    if getattr(err, "errno", None) in (errno.ENOSPC, errno.EDQUOT):
        return f"disk full while recording to {path}: {err}"
    return f"write error while recording to {path}: {err}"


class _CommitFile:
    """The file rosbags' MCAP writer writes its records to, written to the OS in commits.

    Records are collected in memory and written by :meth:`commit`, which BagRecorder calls
    after each finished chunk, so the file on disk always ends at a record boundary. A
    commit that fails (ENOSPC) truncates the file back to the end of the last good commit
    and keeps the bytes: a later commit, once space is back, can still write them.
    """

    def __init__(self, raw):
        self._raw = raw  # io.FileIO, positioned at its end
        self.committed = raw.tell()
        self._buf = bytearray()
        self.tolerant = False  # close() keeps a commit error in .error instead of raising
        self.error = None

    def write(self, data):
        self._buf += data
        return len(data)

    def tell(self):
        return self.committed + len(self._buf)

    @property
    def pending(self):
        return len(self._buf)

    def commit(self):
        """Write the pending bytes; OSError leaves the file as it was before the call."""
        if not self._buf:
            return
        done = 0
        with memoryview(self._buf) as view:
            try:
                while done < len(view):
                    done += self._raw.write(view[done:])
            except OSError:
                # no partial record on disk: the prefix stays readable, and the space
                # a partial write took is given back (metadata.yaml may still fit)
                self._raw.truncate(self.committed)
                self._raw.seek(self.committed)
                raise
        self.committed += done
        self._buf = bytearray()

    def close(self):
        try:
            self.commit()
        except OSError as err:
            if not self.tolerant:
                raise
            self.error = err
        finally:
            self._raw.close()


def _close_writer(writer):
    """Finalizer: close a recorder's writer without raising on I/O errors."""
    if writer.storage is None:
        return
    writer.storage.bio.tolerant = True
    try:
        writer.close()
    except OSError:
        pass


def _discard(writer, path):
    """Remove a bag that failed before it held anything (best effort)."""
    try:
        writer.storage.bio.close()
    except OSError:
        pass
    try:
        writer.storage.path.unlink()
        path.rmdir()
    except OSError:
        pass


class BagRecorder:
    """A new rosbag2 recording (MCAP storage, metadata version 9) that never overwrites.

    The bag folder is ``<root>/<YYYYmmdd-HHMMSS>_<name>``, with ``_2``, ``_3`` ...
    appended when that exists. The folder is created with ``mkdir`` semantics by the
    rosbags Writer (an existing folder makes it fail, and we try the next suffix), so two
    recorders started in the same second, even in two processes, get two folders.

    Parameters
    ----------
    root : str or os.PathLike
        Parent folder of the bags (created if missing).
    name : str
        Label of the run, sanitised to ``[A-Za-z0-9_.-]``.
    topics : iterable, optional
        ``(topic, msgtype)`` or ``(topic, msgtype, qos)`` tuples, or a mapping
        topic -> msgtype, added with :meth:`add_topic`.
    store : Typestore, optional
        Typestore with all message types; default :func:`typestore`.
    custom_data : dict of str, optional
        Stored in metadata.yaml ``custom_data`` (more with :meth:`set_custom_data`).
    flush_interval : float or None
        [s] of log time: the pending MCAP chunk is closed and written to the OS once its
        oldest message is this old (checked at each :meth:`write` and :meth:`flush`).
        None: only when rosbags closes a chunk (1 MiB). Default :data:`FLUSH_INTERVAL`.
    chunk_bytes : int
        The pending chunk is also written once it holds this many bytes (at most
        :data:`ROSBAGS_CHUNK_BYTES`, where rosbags closes it itself).

    Attributes
    ----------
    path : pathlib.Path
        The bag folder.
    message_count : int
        Messages accepted by :meth:`write` (for the recorder's status).
    dropped : int
        Writes not recorded: after :meth:`close`, or after a write error.
    error : str or None
        The first write error (the text of the :class:`BagWriteError`), or one found by
        :meth:`close`; None while all is well.
    failures : list of str
        Everything that failed, in order (the write error, then what :meth:`close` could
        not finish).
    mcap_complete, metadata_written : bool or None
        After :meth:`close`: the MCAP got its summary and footer; metadata.yaml was
        written. None before.

    Notes
    -----
    :meth:`write` takes the CDR bytes exactly as a raw subscription
    (``create_subscription(..., raw=True)``) delivers them; nothing is deserialised.
    All methods are serialised by one lock, so callbacks of a multi-threaded executor may
    write concurrently.

    **What a SIGKILL loses.** Messages go into a pending MCAP chunk in memory. The chunk
    is closed and written to the OS (``write(2)``; no ``fsync``: what the kernel has
    survives a killed process, not a power cut) by the first :meth:`write` or
    :meth:`flush` at which its oldest message is ``flush_interval`` old (log time), or
    once it holds ``chunk_bytes``. A SIGKILL loses that pending chunk: while messages
    keep coming, at most their last ``flush_interval`` (0.25 s); once they stop, the
    ones of the last ``flush_interval`` before, until the next :meth:`flush` -- a node
    that calls ``flush()`` from a timer of period p loses at most ``flush_interval + p``
    of messages, and never more than ``chunk_bytes``. It also loses metadata.yaml and
    the MCAP summary; :func:`open_bag` reads such a bag and says so. The file on disk
    always ends after a whole chunk.

    **A full disk.** A write whose chunk cannot be written raises :class:`BagWriteError`
    once ("disk full while recording to <path>: ..."); from then on writes are dropped
    (False, counted in ``dropped``). The failed chunk stays in memory. :meth:`close`
    never raises on I/O errors: it finishes the MCAP if the space is back (then all
    messages up to the failure are in it), else leaves the complete chunks written
    before the failure (readable with :func:`open_bag`); it writes metadata.yaml if it
    can, with ``custom_data`` ``error``; what it could not do is in ``failures``.

    The bag is closed by :meth:`close`, by leaving the ``with`` block even through an
    exception, and at interpreter exit if still open.

    Examples
    --------
    >>> import tempfile
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     with BagRecorder(tmp, "demo", [("/chatter", "std_msgs/msg/String")]) as rec:
    ...         ok = rec.write_message("/chatter", 1, rec.types["std_msgs/msg/String"](data="hi"))
    ...     list_topics(rec.path)
    {'/chatter': ('std_msgs/msg/String', 1)}
    """

    def __init__(self, root, name="run", topics=(), *, store=None, custom_data=None,
                 flush_interval=FLUSH_INTERVAL, chunk_bytes=ROSBAGS_CHUNK_BYTES):
        if flush_interval is not None and not (isinstance(flush_interval, (int, float))
                                               and 0 < flush_interval < math.inf):
            raise BagError(f"flush_interval = {flush_interval!r}: must be a number > 0 [s] or None")
        if not (isinstance(chunk_bytes, int) and 0 < chunk_bytes):
            raise BagError(f"chunk_bytes = {chunk_bytes!r}: must be an integer > 0")
        self.store = store or typestore()
        self.types = self.store.types
        root = Path(root)
        root.mkdir(parents=True, exist_ok=True)
        base = f"{time.strftime('%Y%m%d-%H%M%S')}_{_label(name)}"
        for i in range(1, 10_000):
            path = root / (base if i == 1 else f"{base}_{i}")
            try:
                writer = Writer(path, version=BAG_VERSION, storage_plugin=StoragePlugin.MCAP)
                writer.open()
                break
            except WriterError:
                if not path.exists():
                    raise
        else:
            raise BagError(f"{root}: no free bag name for {base!r}")
        self.path = path
        storage = writer.storage
        if not all(hasattr(storage, a) for a in ("bio", "chunk", "close_chunk")):
            raise BagError(f"rosbags {_rosbags_version()}: its MCAP writer lacks the chunk "
                           f"interface BagRecorder flushes with (tested with 0.11.9)")
        try:
            storage.bio.flush()  # magic and header; then records go through _CommitFile
        except OSError as err:
            _discard(writer, path)
            raise BagWriteError(_write_error_text(path, err), path, err) from err
        storage.bio = _CommitFile(storage.bio.detach())
        for key, value in (custom_data or {}).items():
            writer.set_custom_data(str(key), str(value))
        self._writer = writer
        self._storage = storage
        self._lock = threading.Lock()
        self._conns = {}
        self._interval_ns = None if flush_interval is None else int(flush_interval * 1e9)
        self._chunk_bytes = min(chunk_bytes, ROSBAGS_CHUNK_BYTES)
        self.dropped = 0
        self.message_count = 0
        self.error = None
        self.failures = []
        self.mcap_complete = self.metadata_written = None
        self._finalizer = weakref.finalize(self, _close_writer, writer)
        for spec in (topics.items() if isinstance(topics, dict) else topics):
            self.add_topic(*spec)

    def add_topic(self, topic, msgtype, qos=None):
        """Declare a topic before writing to it.

        Parameters
        ----------
        topic : str
        msgtype : str
            e.g. ``"sensor_msgs/msg/Imu"``; must be known to the typestore (its
            definition is embedded in the MCAP schema).
        qos : optional
            Offered QoS, see :func:`qos_profile`; stored as ``offered_qos_profiles``.

        Raises
        ------
        BagError
            Unknown type, topic added twice, or recorder closed.
        """
        with self._lock:
            if self._writer is None:
                raise BagError(f"{self.path}: recorder is closed, cannot add {topic}")
            if topic in self._conns:
                raise BagError(f"{self.path}: topic {topic} added twice")
            if msgtype not in self.store.fielddefs:
                raise BagError(f"{self.path}: topic {topic}: unknown message type {msgtype!r}")
            self._conns[topic] = (self._writer.add_connection(
                topic, msgtype, typestore=self.store, offered_qos_profiles=[qos_profile(qos)]), msgtype)

    def set_custom_data(self, key, value):
        """Set a metadata.yaml ``custom_data`` entry (e.g. ``outcome``) before :meth:`close`.

        Raises
        ------
        BagError
            If the recorder is closed.
        """
        with self._lock:
            if self._writer is None:
                raise BagError(f"{self.path}: recorder is closed, cannot set custom data {key!r}")
            self._writer.set_custom_data(str(key), str(value))

    def _flush_locked(self, now_ns=None):
        """Close the pending chunk if it is due (always with ``now_ns`` None) and commit."""
        chunk = self._storage.chunk
        if chunk.msgs and (now_ns is None or chunk.bio.tell() >= self._chunk_bytes or (
                self._interval_ns is not None and now_ns - chunk.message_start_time >= self._interval_ns)):
            self._storage.close_chunk()
        if self._storage.bio.pending:
            self._storage.bio.commit()

    def _fail(self, err, writer):
        """Enter the failed state; returns the BagWriteError to raise."""
        self.error = _write_error_text(self.path, err)
        self.failures.append(self.error)
        writer.set_custom_data("error", self.error)
        return BagWriteError(self.error, self.path, err)

    def write(self, topic, timestamp_ns, data):
        """Write one serialised message.

        Parameters
        ----------
        topic : str
            A topic added before.
        timestamp_ns : int
            Receive time [ns since epoch], the bag's log time (also the clock of
            ``flush_interval``).
        data : bytes or memoryview
            CDR bytes including the 4-byte encapsulation header.

        Returns
        -------
        bool
            False if the message was dropped: the recorder is closed or failed (counted
            in ``dropped``); else True.

        Raises
        ------
        BagWriteError
            Once, when the bag cannot be written (disk full); the message is kept in
            memory for :meth:`close`, later writes are dropped.
        BagError
            If the topic was not added.
        """
        with self._lock:
            if self._writer is None or self.error is not None:
                self.dropped += 1
                return False
            try:
                conn = self._conns[topic][0]
            except KeyError:
                raise BagError(f"{self.path}: topic {topic} was not added") from None
            self._writer.write(conn, timestamp_ns, data)
            self.message_count += 1
            try:
                self._flush_locked(timestamp_ns)
            except OSError as err:
                raise self._fail(err, self._writer) from err
            return True

    def write_message(self, topic, timestamp_ns, msg):
        """Serialise a rosbags message object (from ``self.types``) and write it."""
        return self.write(topic, timestamp_ns, self.store.serialize_cdr(msg, self._conns[topic][1]))

    def flush(self, now_ns=None, *, force=False):
        """Write the pending chunk to the OS if its oldest message is ``flush_interval`` old.

        For a timer of the recording node, so that messages are on disk also when no
        write comes (streams stopped).

        Parameters
        ----------
        now_ns : int, optional
            Current time on the log-time clock [ns since epoch]; default ``time.time_ns()``.
        force : bool
            Write whatever is pending, however young.

        Returns
        -------
        bool
            True if something was written.

        Raises
        ------
        BagWriteError
            As :meth:`write` (once).
        """
        with self._lock:
            if self._writer is None or self.error is not None:
                return False
            before = self._storage.bio.committed
            try:
                self._flush_locked(None if force else (time.time_ns() if now_ns is None else int(now_ns)))
            except OSError as err:
                raise self._fail(err, self._writer) from err
            return self._storage.bio.committed > before

    @property
    def closed(self):
        return self._writer is None

    @property
    def failed(self):
        """True once a write error happened."""
        return self.error is not None

    def close(self):
        """Finish the bag (MCAP summary, metadata.yaml) as far as possible. Safe to call repeatedly.

        Never raises on I/O errors: see the class Notes, and ``failures``.
        """
        with self._lock:
            writer, self._writer = self._writer, None
            if writer is None:
                return
            self._finalizer.detach()
            f = self._storage.bio
            if self.error is None:
                try:
                    self._flush_locked()  # a failure now is still named in metadata.yaml
                except OSError as err:
                    self._fail(err, writer)
            if self.dropped:
                writer.set_custom_data("dropped_messages", str(self.dropped))
            f.tolerant = True
            metapath = self.path / "metadata.yaml"
            try:
                writer.close()
            except OSError as err:
                self.failures.append(f"{metapath} not written: {err}")
                metapath.with_suffix(".yaml.tmp").unlink(missing_ok=True)
                self.metadata_written = False
            else:
                self.metadata_written = True
            finally:
                if not f._raw.closed:  # writer.close() stopped before closing the MCAP
                    f.close()
            self.mcap_complete = f.error is None and not f.pending
            if f.error is not None:
                lost = _write_error_text(self.path, f.error)
                self.failures.append(f"{lost}; the MCAP has no summary, it holds the chunks "
                                     f"written before (first {f.committed} bytes)")
                if self.error is None:
                    self.error = lost
                    if self.metadata_written:
                        _patch_custom_data(metapath, {"error": lost}, self.failures)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False


def _patch_custom_data(metapath, values, failures):
    """Add ``custom_data`` entries to a written metadata.yaml (best effort)."""
    import yaml
    tmp = metapath.with_suffix(".yaml.tmp")
    try:
        doc = yaml.safe_load(metapath.read_text())
        info = doc["rosbag2_bagfile_information"]
        info["custom_data"] = {**(info.get("custom_data") or {}), **values}
        tmp.write_text(yaml.safe_dump(doc, default_flow_style=False))
        tmp.replace(metapath)
    except OSError as err:
        tmp.unlink(missing_ok=True)
        failures.append(f"{metapath}: custom_data error not added: {err}")


def _rosbags_version():
    from importlib.metadata import PackageNotFoundError, version
    try:
        return version("rosbags")
    except PackageNotFoundError:
        return "?"


# ---------------------------------------------------------------------------- MCAP recovery

_U16, _U32, _U64 = struct.Struct("<H"), struct.Struct("<I"), struct.Struct("<Q")
_MAGIC = b"\x89MCAP0\r\n"


def _decompress(kind, data):
    if not kind:
        return data
    if kind == "zstd":
        import zstandard
        return zstandard.ZstdDecompressor().decompress(data)
    if kind == "lz4":
        import lz4.frame
        return lz4.frame.decompress(data)
    raise ValueError(f"unsupported chunk compression {kind!r}")


class _Scan:
    """Sequential MCAP record parser that stops cleanly at the first damaged record."""

    def __init__(self, buf):
        self.buf, self.schemas, self.channels, self.messages = buf, {}, {}, []
        self.metadata, self.channel_metadata, self.footer = {}, {}, False

    def _str(self, b, p):
        n = _U32.unpack_from(b, p)[0]
        return b[p + 4:p + 4 + n].decode(), p + 4 + n

    def _map(self, b, p):
        end, p, values = p + 4 + _U32.unpack_from(b, p)[0], p + 4, {}
        while p < end:
            k, p = self._str(b, p)
            values[k], p = self._str(b, p)
        return values, end

    def records(self, b, pos, end):
        """Parse records in ``b[pos:end]``; return the end of the last complete one."""
        while pos + 9 <= end:
            op, n = b[pos], _U64.unpack_from(b, pos + 1)[0]
            body, nxt = pos + 9, pos + 9 + n
            if op == 0x06:  # chunk: a partial uncompressed chunk is parsed as far as it goes
                kind, p = self._str(b, body + 28)
                size = _U64.unpack_from(b, p)[0] if p + 8 <= end else 0
                if nxt > end:
                    if not kind and p + 8 <= end:
                        self.records(b, p + 8, min(end, p + 8 + size))
                    return pos
                inner = bytes(_decompress(kind, b[p + 8:p + 8 + size]))
                _Scan.records(self, inner, 0, len(inner))
            elif nxt > end:
                return pos
            elif op == 0x03:
                sid = _U16.unpack_from(b, body)[0]
                name, p = self._str(b, body + 2)
                enc, p = self._str(b, p)
                self.schemas[sid] = (name, enc, bytes(b[p + 4:p + 4 + _U32.unpack_from(b, p)[0]]).decode())
            elif op == 0x04:
                cid, sid = _U16.unpack_from(b, body)[0], _U16.unpack_from(b, body + 2)[0]
                topic, p = self._str(b, body + 4)
                _, p = self._str(b, p)  # message encoding
                self.channel_metadata[topic], _ = self._map(b, p)
                self.channels[cid] = (topic, sid)
            elif op == 0x05:
                self.messages.append((_U16.unpack_from(b, body)[0], _U64.unpack_from(b, body + 6)[0],
                                      bytes(b[body + 22:nxt])))
            elif op == 0x0C:  # metadata record (rosbags: "rosbag2", written at close)
                name, p = self._str(b, body)
                self.metadata[name], _ = self._map(b, p)
            elif op == 0x02:  # footer: file complete
                self.footer = True
                return nxt
            pos = nxt
        return pos


def _recover_mcap(path, expected=None):
    """Read what is readable of a damaged MCAP; return (scan, BagWarning)."""
    buf = Path(path).read_bytes()
    if buf[:8] != _MAGIC:
        raise BagError(f"{path}: not an MCAP file (bad magic)")
    scan = _Scan(buf)
    try:
        good = scan.records(buf, 8, len(buf))
    except (struct.error, UnicodeDecodeError, ValueError, ImportError) as err:
        good = 8 if not scan.messages else len(buf)  # unknown point of failure
        note = f" (stopped: {err})"
    else:
        note = ""
    lost = len(buf) - good
    exp = f" of {expected} in metadata.yaml" if expected is not None else ""
    if not note and good == len(buf) and not scan.footer:
        kind = "no_summary"
        msg = (f"{path}: MCAP without summary (its writer never closed it: killed, or the disk "
               f"was full); recovered {len(scan.messages)} messages{exp} from its {good} bytes "
               f"of whole chunks; what the writer held in memory then is lost")
    else:
        kind = "damaged" if note else "truncated"
        msg = (f"{path}: damaged or truncated MCAP{note}; recovered {len(scan.messages)} messages{exp} "
               f"from the first {good} bytes, lost {lost} of {len(buf)} bytes")
    return scan, BagWarning(str(path), msg, len(scan.messages), good, lost, expected, kind)


# ---------------------------------------------------------------------------- reading

def _types_from_defs(defs):
    """Typesdict from (msgtype, encoding, text) as embedded in a bag."""
    types = {}
    for name, enc, text in defs:
        if enc == "ros2msg":
            types.update(get_types_from_msg(_strip_comments(text), name))
        elif enc == "ros2idl":
            for part in text.split("=" * 80 + "\n"):
                if part.strip():
                    types.update(get_types_from_idl(part.split("\n", 1)[1] if part.startswith("IDL: ") else part))
    return types


class Bag:
    """An opened bag: topics, raw messages and a typestore to decode them.

    Use :func:`open_bag` to make one. Attributes: ``path`` (what was given),
    ``topics`` (topic -> (msgtype, count)), ``store`` (typestore with the bag's own
    embedded definitions, else :func:`typestore`), ``warnings`` (list of
    :class:`BagWarning`), ``recovered`` (True if read by the damage-tolerant parser),
    ``metadata`` (the metadata.yaml ``rosbag2_bagfile_information`` dict, None without
    one), ``custom_data`` (its ``custom_data``, else the one in the MCAP's own rosbag2
    metadata record, else {}), ``offered_qos`` (topic -> list of rosbags ``Qos`` as
    recorded, also from a recovered MCAP's channels).
    """

    def __init__(self, path, topics, store, raw_iter, warns=(), recovered=False, metadata=None,
                 custom_data=None, offered_qos=None):
        self.path, self.topics, self.store = path, topics, store
        self._raw_iter, self.warnings, self.recovered = raw_iter, list(warns), recovered
        self.metadata, self.custom_data = metadata, dict(custom_data or {})
        self.offered_qos = dict(offered_qos or {})

    def raw_messages(self, topics=None):
        """Iterate ``(topic, msgtype, t_ns, cdr_bytes)`` in log-time order.

        Parameters
        ----------
        topics : iterable of str, optional
            Restrict to these topics (unknown topics raise BagError).
        """
        if topics is not None:
            topics = set(topics)
            if missing := topics - self.topics.keys():
                raise BagError(f"{self.path}: no topic {', '.join(sorted(missing))}; "
                               f"the bag has {_describe(self.topics)}")
        return self._raw_iter(topics)

    def messages(self, topics=None):
        """Iterate ``(topic, t_ns, msg)`` with rosbags message objects."""
        for topic, typ, t, raw in self.raw_messages(topics):
            yield topic, t, deserialize(self.store, raw, typ)

    def require(self, topic, msgtype=None):
        """Check that ``topic`` exists (with ``msgtype``); return its type."""
        if topic not in self.topics:
            raise BagError(f"{self.path}: topic {topic} not found; the bag has {_describe(self.topics)}")
        have = self.topics[topic][0]
        if msgtype and have != msgtype:
            raise BagError(f"{self.path}: topic {topic} has type {have}, expected {msgtype}")
        return have


def _describe(topics):
    return ", ".join(f"{t} [{m}, {n}]" for t, (m, n) in sorted(topics.items())) or "no topics"


def _mcap_files(path):
    return sorted(path.glob("*.mcap")) if path.is_dir() else [path]


def _read_metadata(path):
    import yaml
    try:
        return yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    except Exception:  # noqa: BLE001 - a damaged metadata.yaml is treated as absent
        return None


def _custom_data_of(serialized):
    """``custom_data`` of the YAML rosbags stores in the MCAP's "rosbag2" metadata record."""
    import yaml
    try:
        return {str(k): str(v) for k, v in (yaml.safe_load(serialized).get("custom_data") or {}).items()}
    except Exception:  # noqa: BLE001 - unreadable: unknown
        return {}


def _mcap_custom_data(path):
    """``custom_data`` from a complete MCAP's rosbag2 metadata record, {} if none."""
    from mcap.reader import make_reader
    try:
        with open(path, "rb") as f:
            for m in make_reader(f).iter_metadata():
                if m.name == "rosbag2":
                    return _custom_data_of(m.metadata.get("serialized_metadata", ""))
    except Exception:  # noqa: BLE001 - a file rosbags read but mcap does not: unknown
        pass
    return {}


def _no_metadata_warning(path, custom_data):
    where = ("custom data read from the MCAP's own rosbag2 record" if custom_data else
             "custom data (move id, outcome, error) unknown")
    return BagWarning(str(path), f"{path}: no metadata.yaml (the recorder did not finish the "
                      f"bag: killed, or the disk was full); topics and counts come from the "
                      f"MCAP, {where}", kind="no_metadata")


def open_bag(path):
    """Open a rosbag2 folder, a folder holding only ``.mcap`` file(s), or one ``.mcap``.

    Parameters
    ----------
    path : str or os.PathLike

    Returns
    -------
    Bag

    Raises
    ------
    BagError
        Missing path, a folder that is not a bag, or a file that is not an MCAP or
        holds no readable message.

    Notes
    -----
    What a killed recorder or a full disk leaves is read, and what is missing is said in
    ``Bag.warnings`` (:class:`BagWarning`, also emitted with :func:`warnings.warn`): a bag
    folder without metadata.yaml (kind ``no_metadata``; its ``custom_data`` is then taken
    from the MCAP's own rosbag2 record if the MCAP was finished), an MCAP without summary
    (``no_summary``: read chunk by chunk up to its end), an MCAP cut inside a record
    (``truncated``: read up to the damage) or otherwise unparsable (``damaged``).
    """
    path = Path(path)
    if not path.exists():
        raise BagError(f"{path}: no such file or folder")
    meta = _read_metadata(path) if path.is_dir() else None
    no_meta = path.is_dir() and meta is None
    target = path
    if path.is_dir() and meta is None:
        files = _mcap_files(path)
        if len(files) != 1:
            raise BagError(f"{path}: not a bag (no metadata.yaml and {len(files)} .mcap files); "
                           f"contents: {sorted(p.name for p in path.iterdir())[:10]}")
        target = files[0]
    elif path.is_file() and path.suffix != ".mcap":
        raise BagError(f"{path}: not a bag (expected a rosbag2 folder or a .mcap file)")
    try:
        reader = AnyReader([target], default_typestore=typestore())
        reader.open()
    except (AnyReaderError, ReaderError, FileNotFoundError, KeyError, ValueError) as err:
        if not _mcap_files(target):
            raise BagError(f"{path}: not a readable bag: {err}") from None
        return _open_recovered(path, target, meta, no_meta)
    topics = {}
    for c in reader.connections:
        typ, n = topics.get(c.topic, (c.msgtype, 0))
        topics[c.topic] = (typ, n + c.msgcount)
    conns = {c.id: c for c in reader.connections}

    def raw_iter(sel):
        cs = [c for c in conns.values() if sel is None or c.topic in sel]
        if not cs:
            return
        for c, t, raw in reader.messages(cs):
            yield c.topic, c.msgtype, t, raw

    if meta is not None:
        custom = {str(k): str(v) for k, v in (meta.get("custom_data") or {}).items()}
    else:
        custom = {}
        for f in _mcap_files(target):
            custom.update(_mcap_custom_data(f))
    warns = [_no_metadata_warning(path, custom)] if no_meta else []
    for w in warns:
        warnings.warn(w.message, RuntimeWarning, stacklevel=2)
    qos = {}
    for c in reader.connections:
        profiles = getattr(c.ext, "offered_qos_profiles", None)
        if profiles and not isinstance(profiles, str):
            qos.setdefault(c.topic, list(profiles))
    bag = Bag(path, topics, reader.typestore, raw_iter, warns, metadata=meta, custom_data=custom,
              offered_qos=qos)
    weakref.finalize(bag, reader.close)
    return bag


def _open_recovered(path, target, meta, no_meta=False):
    scans, warns = [], []
    for f in _mcap_files(target):
        scan, warn = _recover_mcap(f, meta and meta.get("message_count"))
        scans.append(scan)
        warns.append(warn)
    if meta is not None:
        custom = {str(k): str(v) for k, v in (meta.get("custom_data") or {}).items()}
    else:
        custom = {}
        for scan in scans:
            custom.update(_custom_data_of(scan.metadata.get("rosbag2", {}).get("serialized_metadata", "")))
    if no_meta:
        warns.insert(0, _no_metadata_warning(path, custom))
    msgs = [(scan.channels[cid], t, raw) for scan in scans for cid, t, raw in scan.messages
            if cid in scan.channels]
    if not msgs:
        raise BagError("; ".join(w.message for w in warns) + "; nothing readable")
    schemas = {sid: s for scan in scans for sid, s in scan.schemas.items()}
    try:
        types = _types_from_defs(schemas.values())
    except Exception:  # noqa: BLE001 - fall back to our own definitions
        types = {}
    store = get_typestore(Stores.EMPTY)
    store.register({**typestore().fielddefs, **types})
    typ = {topic: schemas[sid][0] for scan in scans for topic, sid in scan.channels.values() if sid in schemas}
    msgs.sort(key=lambda m: m[1])
    topics = {}
    for (topic, _), _, _ in msgs:
        topics[topic] = (typ.get(topic), topics.get(topic, (None, 0))[1] + 1)
    for w in warns:
        warnings.warn(w.message, RuntimeWarning, stacklevel=3)

    def raw_iter(sel):
        for (topic, _), t, raw in msgs:
            if sel is None or topic in sel:
                yield topic, typ.get(topic), t, raw

    qos = {}
    for scan in scans:
        for topic, values in scan.channel_metadata.items():
            try:
                qos.setdefault(topic, parse_qos(values["offered_qos_profiles"]))
            except Exception:  # noqa: BLE001 - none or unreadable: the reader's defaults
                pass
    return Bag(path, topics, store, raw_iter, warns, recovered=True, metadata=meta,
               custom_data=custom, offered_qos=qos)


def list_topics(path):
    """Topics of a bag: ``{topic: (msgtype, message_count)}``."""
    return dict(open_bag(path).topics)


def read_messages(path, topics=None):
    """Iterate ``(topic, t_ns, msg)`` of a bag in log-time order (rosbags messages)."""
    yield from open_bag(path).messages(topics)


# ---------------------------------------------------------------------------- fast columns
# Offsets are into the raw message including the 4-byte encapsulation header; CDR aligns
# relative to the end of that header. A layout function takes one message and returns
# (byte ranges that determine the layout, {field: (offset, dtype, count)}, key).

def _a4(p):
    return ((p - 4 + 3) & ~3) + 4


def _a8(p):
    return ((p - 4 + 7) & ~7) + 4


_STAMP = {"sec": (4, "<i4", 1), "nanosec": (8, "<u4", 1)}


def _header_end(b):
    return 16 + _U32.unpack_from(b, 12)[0]


_BASE = {"bool": "?", "byte": "u1", "char": "u1", "int8": "i1", "uint8": "u1", "int16": "<i2",
         "uint16": "<u2", "int32": "<i4", "uint32": "<u4", "int64": "<i8", "uint64": "<u8",
         "float32": "<f4", "float64": "<f8"}


def _flat_fields(store, msgtype, prefix="", skip=0):
    """``[(path, dtype, count)]`` of a fixed-size type, or None (strings, sequences)."""
    out = []
    for name, (kind, arg) in store.fielddefs[msgtype][1][skip:]:
        path = prefix + name
        if kind == 1 and arg[0] in _BASE:  # BASE
            out.append((path, _BASE[arg[0]], 1))
        elif kind == 2:  # NAME: nested message
            sub = _flat_fields(store, arg, path + ".")
            if sub is None:
                return None
            out += sub
        elif kind == 3 and arg[0][0] == 1 and arg[0][1][0] in _BASE:  # ARRAY of base
            out.append((path, _BASE[arg[0][1][0]], arg[1]))
        else:
            return None
    return out


@functools.lru_cache(maxsize=64)
def _flat_layout(store, msgtype):
    """Layout function for ``std_msgs/Header header`` followed by fixed-size fields."""
    fields = store.fielddefs[msgtype][1]
    if not fields or fields[0] != ("header", (2, "std_msgs/msg/Header")):
        return None
    flat = _flat_fields(store, msgtype, skip=1)
    if flat is None:
        return None

    def layout(b):
        p, cols = _header_end(b), dict(_STAMP)
        for path, dt, cnt in flat:
            size = np.dtype(dt).itemsize
            p = ((p - 4 + size - 1) // size) * size + 4
            cols[path] = (p, dt, cnt)
            p += size * cnt
        return [(12, 16)], cols, None
    return layout


def _layout_joint_state(b):
    # exact ranges of the counts and strings, not the padding (rmw leaves it uninitialised)
    he = _header_end(b)
    p = _a4(he)
    fixed, names = [(12, he), (p, p + 4)], []
    p += 4
    for _ in range(_U32.unpack_from(b, p - 4)[0]):
        p = _a4(p)
        k = _U32.unpack_from(b, p)[0]
        fixed.append((p, p + 4 + k))
        names.append(bytes(b[p + 4:p + 4 + k]))
        p += 4 + k
    fields = dict(_STAMP)
    for name in ("position", "velocity", "effort"):
        p = _a4(p)
        k = _U32.unpack_from(b, p)[0]
        fixed.append((p, p + 4))
        data = _a8(p + 4) if k else p + 4
        fields[name] = (data, "<f8", k)
        p = data + 8 * k
    return fixed, fields, tuple(names)


def _fast_columns(raws, layout):
    """Decode fields of little-endian CDR messages as numpy columns.

    Messages are grouped by length; within a group, the rows whose layout-determining
    bytes equal those of a reference row share its offsets and are sliced at once.

    Returns
    -------
    cols : dict of ndarray or None
        ``{field: (n, count) array}``; rows where ``ok`` is False are zero.
    ok : ndarray of bool
        False for messages left to the caller: not CDR little-endian, or with a layout
        key or field counts differing from the first decoded message's.
    """
    n = len(raws)
    ok = np.zeros(n, bool)
    cols, key0 = None, None
    lens = np.fromiter(map(len, raws), np.int64, n)
    le = np.fromiter((r[:2] == b"\0\1" for r in raws), bool, n)
    for length in np.unique(lens[le]):
        rows = np.flatnonzero((lens == length) & le)
        block = np.frombuffer(b"".join([raws[i] for i in rows]), np.uint8).reshape(len(rows), length)
        while len(rows):
            fixed, fields, key = layout(raws[rows[0]])
            same = np.ones(len(rows), bool)
            for a, b in fixed:
                same &= (block[:, a:b] == block[0, a:b]).all(axis=1)
            if cols is None:
                cols, key0 = {k: np.zeros((n, c), dt) for k, (_, dt, c) in fields.items()}, key
            if key == key0 and all(cols[k].shape[1] == c for k, (_, _, c) in fields.items()):
                sub, idx = block[same], rows[same]
                for k, (off, dt, c) in fields.items():
                    cols[k][idx] = sub[:, off:off + np.dtype(dt).itemsize * c].copy().view(dt)
                ok[idx] = True
            rows, block = rows[~same], block[~same]
    return cols, ok


def _decode(raws, msgtype, store, extract, fast=True):
    """Columns ``{field: (n, k) array}`` of messages, fast path with exact fallback.

    ``extract(msg)`` returns the same fields from a deserialised message; it is used for
    the rows the fast path leaves (and for all rows with ``fast=False``).
    """
    layout = (_layout_joint_state if msgtype == JOINT_STATE else _flat_layout(store, msgtype)) if fast else None
    cols, ok = _fast_columns(raws, layout) if layout and raws else (None, np.zeros(len(raws), bool))
    for i in np.flatnonzero(~ok):
        vals = extract(deserialize(store, raws[i], msgtype))
        if cols is None:
            cols = {k: np.zeros((len(raws), np.size(v)), np.asarray(v).dtype if k not in _STAMP else np.int64)
                    for k, v in vals.items()}
        for k, v in vals.items():
            v = np.ravel(v)
            if cols[k].shape[1] != v.size:  # ragged (e.g. joint count changes): pad with NaN
                grow = np.full((len(raws), max(v.size, cols[k].shape[1])), np.nan)
                grow[:, :cols[k].shape[1]] = cols[k]
                cols[k] = grow
            cols[k][i, :v.size] = v
    return cols




def _stamp_fields(msg):
    return {"sec": msg.header.stamp.sec, "nanosec": msg.header.stamp.nanosec}


def _ns(cols):
    return cols["sec"][:, 0].astype(np.int64) * 1_000_000_000 + cols["nanosec"][:, 0].astype(np.int64)


ANGLE = "zvshape_interfaces/msg/PendulumAngle"
PLAN = "zvshape_interfaces/msg/MovePlan"
#: Setpoint.phase values (zvshape_interfaces/msg/Setpoint)
PHASE_HOLD, PHASE_PREROLL, PHASE_MOVE, PHASE_STOP = 0, 1, 2, 3


# ---------------------------------------------------------------------------- load_run

@dataclasses.dataclass
class Run:
    """The arrays of one recorded run, as :func:`load_run` returns them.

    Stamps are header stamps: ``*_stamp_ns`` exact int64 [ns since epoch], ``*_t`` the
    same in float64 seconds (about 0.2 us resolution at present epoch values).
    Absent optional topics give empty arrays / lists.

    Attributes
    ----------
    path : str
    topics : dict
        topic -> (msgtype, count) of the whole bag.
    gyro_stamp_ns, gyro_t, gyro_rate : ndarray
        Gyro samples; ``gyro_rate`` [rad/s] is ``angular_velocity.<gyro_axis>``.
    gyro_axis : str
    carriage_stamp_ns, carriage_t, carriage_position, carriage_velocity : ndarray
        Carriage joint state [m], [m/s] (NaN where the message has no velocity).
    carriage_joint : str or None
        Name of the joint used.
    setpoints : dict of ndarray
        ``stamp_ns, t, seq, move_id, move_sample, phase, position, velocity,
        acceleration, last``. Bags recorded before ``Setpoint.phase`` existed get
        ``phase`` = PHASE_MOVE where ``move_id`` is set, else PHASE_HOLD.
    angle : dict of ndarray
        Evaluator's PendulumAngle stream: ``stamp_ns, t, angle, rate, bias``.
    events, reports, plans : list of dict
        MoveEvent, ResidualReport and MovePlan messages as nested dicts, each with an
        added ``"log_time_ns"`` (bag receive time).
    requests, trajectories : list of dict
        MoveRequest and JointTrajectory of each move: from the MovePlan messages (with
        an added ``"move_id"``), or, in bags recorded before MovePlan, from the old
        request and planned-trajectory topics (no ``"move_id"``).
    warnings : list of BagWarning
    custom_data : dict of str
        metadata.yaml ``custom_data`` (``move_id``, ``outcome``, ``error`` ... as the
        recorder stored them; from the MCAP if metadata.yaml is missing), {} if unknown.
    recovered : bool
        The MCAP was read by the damage-tolerant parser (see ``warnings``).
    has_metadata : bool or None
        The bag folder has a readable metadata.yaml; None for a single ``.mcap`` file.
    """

    path: str
    topics: dict
    gyro_stamp_ns: np.ndarray
    gyro_t: np.ndarray
    gyro_rate: np.ndarray
    gyro_axis: str
    carriage_stamp_ns: np.ndarray
    carriage_t: np.ndarray
    carriage_position: np.ndarray
    carriage_velocity: np.ndarray
    carriage_joint: str | None
    setpoints: dict
    angle: dict
    events: list
    reports: list
    requests: list
    trajectories: list
    warnings: list
    plans: list = dataclasses.field(default_factory=list)
    custom_data: dict = dataclasses.field(default_factory=dict)
    recovered: bool = False
    has_metadata: bool | None = None


def _stream(raws, msgtype, store, extract, fast):
    cols = _decode(raws, msgtype, store, lambda m: {**_stamp_fields(m), **extract(m)}, fast) if raws else None
    if cols is None:
        return None
    ns = _ns(cols)
    return {"stamp_ns": ns, "t": cols["sec"][:, 0] + cols["nanosec"][:, 0] * 1e-9,
            **{k: v for k, v in cols.items() if k not in _STAMP}}


def _flat_stream(raws, msgtype, store, fast, squeeze=False):
    """Columns of a header + fixed-size message stream: ``stamp_ns``, ``t`` and each
    field by dotted path (``angular_velocity.z``); None without messages unless
    ``squeeze`` (then empty 1-D arrays, and every column 1-D)."""
    if msgtype not in store.fielddefs:  # not in the bag: our definitions give the empty columns
        store = typestore()
    flat = _flat_fields(store, msgtype, skip=1) or []

    def extract(m):
        out = {}
        for path, _, _ in flat:
            v = m
            for part in path.split("."):
                v = getattr(v, part)
            out[path] = np.ravel(v)
        return out
    d = _stream(raws, msgtype, store, extract, fast)
    if not squeeze:
        return d
    if d is None:
        d = {"stamp_ns": np.zeros(0, np.int64), "t": np.zeros(0)}
        d.update({p: np.zeros(0, np.dtype(dt)) for p, dt, _ in flat})
    d = {k: (v[:, 0] if v.ndim == 2 and v.shape[1] == 1 else v) for k, v in d.items()}
    return d


def load_run(path, gyro_topic="/zvshape/gyro", carriage_topic="/zvshape/carriage/joint_states",
             setpoint_topic="/zvshape/setpoint", *, gyro_axis="z", carriage_joint=None,
             angle_topic="/zvshape/theta", event_topic="/zvshape/move_event",
             report_topic="/zvshape/report", plan_topic="/zvshape/move_plan",
             request_topic="/zvshape/request", trajectory_topic="/zvshape/planned_trajectory",
             require=("gyro", "carriage"), fast=True):
    """Load the streams of one run into numpy arrays.

    Parameters
    ----------
    path : str or os.PathLike
        Bag folder or ``.mcap`` file (see :func:`open_bag`).
    gyro_topic : str
        ``sensor_msgs/msg/Imu`` topic of the pendulum gyro.
    carriage_topic : str
        ``sensor_msgs/msg/JointState`` topic of the carriage.
    setpoint_topic : str
        ``zvshape_interfaces/msg/Setpoint`` topic.
    gyro_axis : {"x", "y", "z"}
        Component of ``angular_velocity`` that is the pendulum rate. Default "z": the
        rig's gyro frame has z perpendicular to the swing plane (the pendulum's hinge
        axis), so a planar swing appears only on z. Choose another for bags whose gyro
        is mounted otherwise.
    carriage_joint : str or None
        Joint name in the JointState; None takes ``"carriage"`` if present, else the
        first joint.
    angle_topic, event_topic, report_topic, plan_topic : str or None
        Optional topics (None or absent: empty result): the evaluator's PendulumAngle,
        MoveEvent, ResidualReport and the player's MovePlan.
    request_topic, trajectory_topic : str or None
        The MoveRequest and JointTrajectory topics of bags recorded before MovePlan
        replaced them; read only if the bag has no ``plan_topic``.
    require : tuple of {"gyro", "carriage", "setpoint"}
        Streams that must be present.
    fast : bool
        Decode the 1 kHz streams from the CDR bytes at computed offsets (exact, with
        per-message fallback to ``deserialize_cdr``); False deserialises every message.

    Returns
    -------
    Run

    Raises
    ------
    BagError
        Unreadable bag, a required topic missing (the message lists the bag's topics),
        or a topic of the wrong type (the message names expected and actual types).
    """
    if gyro_axis not in ("x", "y", "z"):
        raise BagError(f"{path}: gyro_axis must be x, y or z, not {gyro_axis!r}")
    bag = open_bag(path)
    spec = {"gyro": (gyro_topic, IMU), "carriage": (carriage_topic, JOINT_STATE),
            "setpoint": (setpoint_topic, SETPOINT), "angle": (angle_topic, ANGLE),
            "event": (event_topic, "zvshape_interfaces/msg/MoveEvent"),
            "report": (report_topic, "zvshape_interfaces/msg/ResidualReport"),
            "plan": (plan_topic, PLAN),
            "request": (request_topic, "zvshape_interfaces/msg/MoveRequest"),
            "trajectory": (trajectory_topic, "trajectory_msgs/msg/JointTrajectory")}
    for role in require:
        bag.require(spec[role][0], spec[role][1])
    use = {}
    for role, (topic, typ) in spec.items():
        if role in ("request", "trajectory") and plan_topic in bag.topics:
            continue  # the plan holds both
        if topic and topic in bag.topics:
            bag.require(topic, typ)
            use[topic] = role
    raws = {role: [] for role in spec}
    logs = {role: [] for role in spec}
    for topic, _, t, raw in bag.raw_messages(use):
        raws[use[topic]].append(raw)
        logs[use[topic]].append(t)
    store = bag.store
    gyro = _flat_stream(raws["gyro"], IMU, store, fast)
    joint, car = None, None
    if raws["carriage"]:
        names = list(deserialize(store, raws["carriage"][0], JOINT_STATE).name)
        joint = carriage_joint or ("carriage" if "carriage" in names else (names[0] if names else None))
        if carriage_joint and carriage_joint not in names:
            raise BagError(f"{path}: topic {carriage_topic}: no joint {carriage_joint!r}, it has {names}")

        def ext(m):
            mn = list(m.name)
            idx = [mn.index(n) if n in mn else -1 for n in names] if names else range(len(m.position))
            return {f: [getattr(m, f)[i] if 0 <= i < len(getattr(m, f)) else np.nan for i in idx]
                    for f in ("position", "velocity", "effort")}
        car = _stream(raws["carriage"], JOINT_STATE, store, ext, fast)
    j = names.index(joint) if joint in (names if car else []) else 0

    def col(d, k, i=0):
        if d is None or d[k].shape[1] <= i:
            return np.full(len(d["t"]) if d else 0, np.nan)
        return d[k][:, i].astype(np.float64)

    setpoints = _flat_stream(raws["setpoint"], SETPOINT, store, fast, squeeze=True)
    if "phase" not in setpoints:  # recorded before Setpoint.phase: a move id meant moving
        setpoints["phase"] = np.where(setpoints["move_id"] != 0, PHASE_MOVE, PHASE_HOLD).astype(np.uint8)
    angle = _flat_stream(raws["angle"], ANGLE, store, fast, squeeze=True)

    def dicts(role):
        typ = spec[role][1]
        return [{**_to_dict(deserialize(store, r, typ)), "log_time_ns": t} for r, t in zip(raws[role], logs[role])]

    plans = dicts("plan")
    if plans:
        requests = [{**p["request"], "move_id": p["move_id"], "log_time_ns": p["log_time_ns"]} for p in plans]
        trajectories = [{**p["trajectory"], "move_id": p["move_id"], "log_time_ns": p["log_time_ns"]}
                        for p in plans]
    else:
        requests, trajectories = dicts("request"), dicts("trajectory")
    empty_i = np.zeros(0, np.int64)
    return Run(str(path), dict(bag.topics),
               gyro["stamp_ns"] if gyro else empty_i, gyro["t"] if gyro else np.zeros(0),
               col(gyro, "angular_velocity." + gyro_axis), gyro_axis,
               car["stamp_ns"] if car else empty_i, car["t"] if car else np.zeros(0),
               col(car, "position", j), col(car, "velocity", j), joint, setpoints, angle,
               dicts("event"), dicts("report"), requests, trajectories, list(bag.warnings),
               plans, dict(bag.custom_data), bag.recovered,
               (bag.metadata is not None) if Path(path).is_dir() else None)


def find_gaps(stamps, nominal_period, factor=3.0):
    """Indices where a sample stream has a gap.

    Parameters
    ----------
    stamps : array_like
        Sample times [s], ascending.
    nominal_period : float
        Expected sample period [s], > 0.
    factor : float
        A step longer than ``factor * nominal_period`` is a gap.

    Returns
    -------
    ndarray of int
        ``i`` such that a gap lies between ``stamps[i]`` and ``stamps[i + 1]``.

    Examples
    --------
    >>> find_gaps([0.0, 0.001, 0.002, 0.010, 0.011], 0.001)
    array([2])
    """
    if not nominal_period > 0:
        raise ValueError(f"nominal_period must be > 0, got {nominal_period}")
    return np.flatnonzero(np.diff(np.asarray(stamps, dtype=float)) > factor * nominal_period)
