"""Writing a bag: :class:`BagRecorder`, the recorder node's writer, and the QoS it stores.

Raw CDR writes through the rosbags MCAP writer, never overwriting, thread safe, with the
pending chunk written to the OS at least every :data:`FLUSH_INTERVAL` of log time so that
a killed recorder loses at most that; a full disk fails the bag once, not the caller.
"""

from __future__ import annotations

import errno
import math
import re
import threading
import time
import weakref
from pathlib import Path

from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import StoragePlugin, Writer, WriterError

from zvshape_ros.bag.errors import BagError, BagWriteError
from zvshape_ros.bag.types import typestore


BAG_VERSION = 9  # rosbag2 metadata version of Jazzy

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
        Messages accepted by :meth:`write` (for the recorder's status), those waiting
        for a log time included.
    waiting : int
        Messages written without a log time that wait for one (see :meth:`write`).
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
    write concurrently, and another thread may close the bag meanwhile: a message is in
    the bag if and only if its :meth:`write` returned True.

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
    >>> from zvshape_ros.bag.reader import list_topics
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
        self._waiting = []  # (connection, data) written without a log time yet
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
        timestamp_ns : int or None
            Receive time [ns since epoch], the bag's log time (also the clock of
            ``flush_interval``). None: not known yet (a simulated clock that has not
            started); the message waits in memory and is written with the log time of
            the next write that has one, or of :meth:`close`, in the order written.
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
            self.message_count += 1
            if timestamp_ns is None:
                self._waiting.append((conn, bytes(data)))
                return True
            self._write_waiting(timestamp_ns)
            self._writer.write(conn, timestamp_ns, data)
            try:
                self._flush_locked(timestamp_ns)
            except OSError as err:
                raise self._fail(err, self._writer) from err
            return True

    def _write_waiting(self, timestamp_ns):
        waiting, self._waiting = self._waiting, []
        for conn, data in waiting:
            self._writer.write(conn, timestamp_ns, data)

    @property
    def waiting(self):
        return len(self._waiting)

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

    def close(self, log_time_ns=None):
        """Finish the bag (MCAP summary, metadata.yaml) as far as possible. Safe to call repeatedly.

        Never raises on I/O errors: see the class Notes, and ``failures``.

        Parameters
        ----------
        log_time_ns : int, optional
            Log time [ns since epoch] of the messages still waiting for one (written
            without a time, see :meth:`write`); default ``time.time_ns()``.
        """
        with self._lock:
            if self._writer is not None and self._waiting:
                self._write_waiting(time.time_ns() if log_time_ns is None else int(log_time_ns))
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

    def abandon(self):
        """Give the bag up without finishing it, for a writer stuck in a call into it (a
        disk that hangs): nothing more is written, not even at interpreter exit. What is
        on disk reads as a killed recorder's bag (:func:`open_bag`)."""
        self._finalizer.detach()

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
