"""The typestore and the message types of the suite's bags.

Jazzy's types plus the ``zvshape_interfaces`` messages parsed from their ``.msg`` files
(installed or in the checkout), built once; definitions embedded in a bag; CDR
deserialisation that tolerates rmw's trailing padding.
"""

from __future__ import annotations

import dataclasses
import functools
import os
import sys
from pathlib import Path

from rosbags.serde import SerdeError
from rosbags.typesys import Stores, get_types_from_idl, get_types_from_msg, get_typestore

from zvshape_ros.bag.errors import BagError


IMU = "sensor_msgs/msg/Imu"
JOINT_STATE = "sensor_msgs/msg/JointState"
SETPOINT = "zvshape_interfaces/msg/Setpoint"
INTERFACE_PACKAGE = "zvshape_interfaces"
ANGLE = "zvshape_interfaces/msg/PendulumAngle"
PLAN = "zvshape_interfaces/msg/MovePlan"
#: Setpoint.phase values (zvshape_interfaces/msg/Setpoint)
PHASE_HOLD, PHASE_PREROLL, PHASE_MOVE, PHASE_STOP = 0, 1, 2, 3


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


def to_dict(msg):
    """A rosbags message as nested dicts (numpy arrays kept, __msgtype__ dropped)."""
    if dataclasses.is_dataclass(msg):
        return {f.name: to_dict(getattr(msg, f.name)) for f in dataclasses.fields(msg)}
    if isinstance(msg, list):
        return [to_dict(x) for x in msg]
    return msg


def types_from_defs(defs):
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
