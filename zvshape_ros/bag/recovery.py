"""Recovery of a damaged MCAP: what a killed writer (no summary) or a truncated file holds.

Read by :func:`zvshape_ros.bag.reader.open_bag` when rosbags cannot open a file. The
records are read one by one by the mcap library's
:class:`~mcap.stream_reader.StreamReader`, which also decompresses the chunks, from a view
of the file that refuses a read past its end, so that reading stops at the first record
the file does not hold whole. Only a partly written uncompressed chunk, which
StreamReader reads whole or not at all, is opened here, to read the records it does hold.
"""

from __future__ import annotations

import dataclasses
import struct
from pathlib import Path

from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, Footer, Message, Metadata, Schema
from mcap.stream_reader import StreamReader, breakup_chunk

from zvshape_ros.bag.errors import BagError, BagWarning

_MAGIC = b"\x89MCAP0\r\n"
#: a chunk's fixed fields before its compression string: start and end time, size, crc
_CHUNK_TIMES_SIZE_CRC = 8 + 8 + 8 + 4


class _Cut(Exception):
    """A read went past the end of the data: the record being read is not whole."""


class _View:
    """``data[pos:end]`` read as a stream whose reads are whole or raise :class:`_Cut`.

    StreamReader takes a short read for the rest of a record; this makes the end of the
    data the end of the last whole record.
    """

    def __init__(self, data, pos, end=None):
        self.data, self.pos, self.end = data, pos, len(data) if end is None else min(end, len(data))

    def read(self, n):
        if self.pos + n > self.end:
            raise _Cut
        self.pos += n
        return self.data[self.pos - n:self.pos]


@dataclasses.dataclass
class Recovered:
    """The records read from a damaged MCAP, in file order.

    Attributes
    ----------
    schemas : dict
        schema id -> (name, encoding, definition text).
    channels : dict
        channel id -> (topic, schema id).
    channel_metadata : dict
        topic -> the channel's metadata (rosbag2: ``offered_qos_profiles``).
    messages : list
        (channel id, log time [ns], CDR bytes).
    metadata : dict
        name -> metadata record (rosbags writes "rosbag2" at close).
    footer : bool
        The file's footer was read (the file is complete).
    """

    schemas: dict = dataclasses.field(default_factory=dict)
    channels: dict = dataclasses.field(default_factory=dict)
    channel_metadata: dict = dataclasses.field(default_factory=dict)
    messages: list = dataclasses.field(default_factory=list)
    metadata: dict = dataclasses.field(default_factory=dict)
    footer: bool = False

    def add(self, record):
        if isinstance(record, Message):
            self.messages.append((record.channel_id, record.log_time, record.data))
        elif isinstance(record, Chunk):
            for inner in breakup_chunk(record):
                self.add(inner)
        elif isinstance(record, Schema):
            self.schemas[record.id] = (record.name, record.encoding, record.data.decode())
        elif isinstance(record, Channel):
            self.channel_metadata[record.topic] = record.metadata
            self.channels[record.id] = (record.topic, record.schema_id)
        elif isinstance(record, Metadata):
            self.metadata[record.name] = record.metadata
        elif isinstance(record, Footer):
            self.footer = True


def _read_records(view, found):
    """Add the whole records of ``view`` to ``found``; return where the last one ends."""
    good = view.pos
    try:
        for record in StreamReader(view, skip_magic=True, emit_chunks=True).records:
            found.add(record)
            good = view.pos
            if found.footer:
                break
    except _Cut:
        pass
    return good


def _read_partial_chunk(data, pos, found):
    """Add the whole records of the uncompressed chunk record cut short at ``data[pos:]``."""
    head = _View(data, pos + 9 + _CHUNK_TIMES_SIZE_CRC)  # after opcode and record length
    try:
        compression = head.read(struct.unpack("<I", head.read(4))[0])
        size = struct.unpack("<Q", head.read(8))[0]
    except _Cut:
        return
    if not compression:  # a compressed chunk cut short cannot be decompressed
        _read_records(_View(data, head.pos, head.pos + size), found)


def recover_mcap(path, expected=None):
    """Read what is readable of a damaged MCAP.

    Parameters
    ----------
    path : str or os.PathLike
        The ``.mcap`` file.
    expected : int or None
        Message count of metadata.yaml, for the warning.

    Returns
    -------
    (Recovered, BagWarning)

    Raises
    ------
    BagError
        If the file is not an MCAP (bad magic).
    """
    data = Path(path).read_bytes()
    if data[:8] != _MAGIC:
        raise BagError(f"{path}: not an MCAP file (bad magic)")
    found = Recovered()
    try:
        good = _read_records(_View(data, len(_MAGIC)), found)
        if good < len(data) and not found.footer and data[good] == Opcode.CHUNK:
            _read_partial_chunk(data, good, found)
    except (McapError, struct.error, ValueError, ImportError) as err:
        good = 8 if not found.messages else len(data)  # unknown point of failure
        note = f" (stopped: {err})"
    else:
        note = ""
    lost = len(data) - good
    exp = f" of {expected} in metadata.yaml" if expected is not None else ""
    if not note and good == len(data) and not found.footer:
        kind = "no_summary"
        msg = (f"{path}: MCAP without summary (its writer never closed it: killed, or the disk "
               f"was full); recovered {len(found.messages)} messages{exp} from its {good} bytes "
               f"of whole chunks; what the writer held in memory then is lost")
    else:
        kind = "damaged" if note else "truncated"
        msg = (f"{path}: damaged or truncated MCAP{note}; recovered {len(found.messages)} messages{exp} "
               f"from the first {good} bytes, lost {lost} of {len(data)} bytes")
    return found, BagWarning(str(path), msg, len(found.messages), good, lost, expected, kind)
