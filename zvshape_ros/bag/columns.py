"""The fast column decoder: fields of 1 kHz CDR streams sliced at computed offsets.

Used by :func:`zvshape_ros.bag.run.load_run` (``fast=True``); every message it cannot
decode is deserialised by rosbags instead, so the columns are exact either way.
"""

from __future__ import annotations

import functools
import struct

import numpy as np

from zvshape_ros.bag.types import JOINT_STATE, deserialize


_U32 = struct.Struct("<I")

# Offsets are into the raw message including the 4-byte encapsulation header; CDR aligns
# relative to the end of that header. A layout function takes one message and returns
# (byte ranges that determine the layout, {field: (offset, dtype, count)}, key).

def _a4(p):
    return ((p - 4 + 3) & ~3) + 4


def _a8(p):
    return ((p - 4 + 7) & ~7) + 4


STAMP = {"sec": (4, "<i4", 1), "nanosec": (8, "<u4", 1)}


def _header_end(b):
    return 16 + _U32.unpack_from(b, 12)[0]


_BASE = {"bool": "?", "byte": "u1", "char": "u1", "int8": "i1", "uint8": "u1", "int16": "<i2",
         "uint16": "<u2", "int32": "<i4", "uint32": "<u4", "int64": "<i8", "uint64": "<u8",
         "float32": "<f4", "float64": "<f8"}


def flat_fields(store, msgtype, prefix="", skip=0):
    """``[(path, dtype, count)]`` of a fixed-size type, or None (strings, sequences)."""
    out = []
    for name, (kind, arg) in store.fielddefs[msgtype][1][skip:]:
        path = prefix + name
        if kind == 1 and arg[0] in _BASE:  # BASE
            out.append((path, _BASE[arg[0]], 1))
        elif kind == 2:  # NAME: nested message
            sub = flat_fields(store, arg, path + ".")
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
    flat = flat_fields(store, msgtype, skip=1)
    if flat is None:
        return None

    def layout(b):
        p, cols = _header_end(b), dict(STAMP)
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
    fields = dict(STAMP)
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


def decode(raws, msgtype, store, extract, fast=True):
    """Columns ``{field: (n, k) array}`` of messages, fast path with exact fallback.

    ``extract(msg)`` returns the same fields from a deserialised message; it is used for
    the rows the fast path leaves (and for all rows with ``fast=False``).
    """
    layout = (_layout_joint_state if msgtype == JOINT_STATE else _flat_layout(store, msgtype)) if fast else None
    cols, ok = _fast_columns(raws, layout) if layout and raws else (None, np.zeros(len(raws), bool))
    for i in np.flatnonzero(~ok):
        vals = extract(deserialize(store, raws[i], msgtype))
        if cols is None:
            cols = {k: np.zeros((len(raws), np.size(v)), np.asarray(v).dtype if k not in STAMP else np.int64)
                    for k, v in vals.items()}
        for k, v in vals.items():
            v = np.ravel(v)
            if cols[k].shape[1] != v.size:  # ragged (e.g. joint count changes): pad with NaN
                grow = np.full((len(raws), max(v.size, cols[k].shape[1])), np.nan)
                grow[:, :cols[k].shape[1]] = cols[k]
                cols[k] = grow
            cols[k][i, :v.size] = v
    return cols
