"""Reading a bag: :func:`open_bag` -> :class:`Bag` (topics, raw messages, typestore).

A rosbag2 folder, a folder holding one ``.mcap``, or one ``.mcap`` file, read with
rosbags; what a killed recorder or a full disk leaves is read by
:mod:`zvshape_ros.bag.recovery` and said in ``Bag.warnings``.
"""

from __future__ import annotations

import warnings
import weakref
from pathlib import Path

from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.rosbag2 import ReaderError
from rosbags.rosbag2.metadata import parse_qos
from rosbags.typesys import Stores, get_typestore

from zvshape_ros.bag.errors import BagError, BagWarning
from zvshape_ros.bag.recovery import recover_mcap
from zvshape_ros.bag.types import deserialize, types_from_defs, typestore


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
        scan, warn = recover_mcap(f, meta and meta.get("message_count"))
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
        types = types_from_defs(schemas.values())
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
