"""Recovery of a damaged MCAP: what a killed writer (no summary) or a truncated file holds.

Read by :func:`zvshape_ros.bag.reader.open_bag` when rosbags cannot open a file.
"""

from __future__ import annotations

import struct
from pathlib import Path

from zvshape_ros.bag.errors import BagError, BagWarning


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


def recover_mcap(path, expected=None):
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
