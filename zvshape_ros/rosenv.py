"""The one place that decides where DDS traffic may go.

Every harness of the project (the ``zvshape`` CLI with its launcher and demo, the test
session, the benchmarks) calls :func:`apply` before rclpy starts; the nodes it starts
inherit the confinement. The node executables themselves (``ros2 run``, ``ros2 launch``)
obey the user's ROS environment, as every ROS node does.
By default DDS stays on loopback: ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and no
static peers. Only the deliberate option ``ZVSHAPE_NETWORK=rig`` (or ``--network rig``
on the CLI) leaves the discovery range to the user's environment, for a real rig network.

:func:`claim_domain` picks a ``ROS_DOMAIN_ID`` that no other run on this machine holds
(an advisory lock file per id), so parallel test sessions and demos never meet.
"""

import atexit
import contextlib
import fcntl
import os
import random
import sys
import tempfile
from pathlib import Path

LOOPBACK = "loopback"
RIG = "rig"
_LOCK_DIR = os.path.join(tempfile.gettempdir(), "zvshape_ros_domains")
# Fast DDS maps domain d to UDP ports 7400 + 250 d (+ offsets): d <= 232 stays valid.
_DOMAIN_RANGE = range(1, 200)
#: Where the next claim on this machine starts looking (an index into _DOMAIN_RANGE).
_COUNTER = "next"
_held = {}


def network_mode(environ=None):
    """``"rig"`` if the user deliberately opened the network, else ``"loopback"``."""
    environ = os.environ if environ is None else environ
    mode = environ.get("ZVSHAPE_NETWORK", LOOPBACK).strip().lower() or LOOPBACK
    if mode not in (LOOPBACK, RIG):
        raise ValueError(f"ZVSHAPE_NETWORK = {mode!r}: must be 'loopback' (default) or 'rig'")
    return mode


def apply(environ=None, network=None):
    """Confine DDS to loopback unless the rig network was chosen on purpose.

    Parameters
    ----------
    environ : dict, optional
        Environment to edit (default ``os.environ``, inherited by child processes).
    network : {"loopback", "rig"}, optional
        Overrides ``ZVSHAPE_NETWORK``.

    Returns
    -------
    str
        The mode in force.
    """
    environ = os.environ if environ is None else environ
    if network is not None:
        environ["ZVSHAPE_NETWORK"] = network
    mode = network_mode(environ)
    if mode == LOOPBACK:
        environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
        environ.pop("ROS_STATIC_PEERS", None)
    return mode


#: Fast DDS profile shipped in config/: services wait for a new client's reader (issue: lost
#: answers on a busy machine); see the file's comment.
SERVICE_PROFILE = "fastdds_profiles.xml"
PROFILE_VARIABLE = "FASTRTPS_DEFAULT_PROFILES_FILE"


def service_profile_path():
    """The shipped Fast DDS profile: the source checkout's ``config/`` or the installed share."""
    for folder in (Path(__file__).resolve().parents[1] / "config",
                   Path(sys.prefix) / "share" / "zvshape_ros" / "config"):
        if (folder / SERVICE_PROFILE).is_file():
            return folder / SERVICE_PROFILE
    return None


def use_service_profile(environ=None):
    """Point ``FASTRTPS_DEFAULT_PROFILES_FILE`` at the shipped profile unless the user set one.

    Called by every node executable and harness before rclpy starts; a profile of the
    user's own is left alone. Returns the path in force ("" if none).
    """
    environ = os.environ if environ is None else environ
    if not environ.get(PROFILE_VARIABLE):
        path = service_profile_path()
        if path is not None:
            environ[PROFILE_VARIABLE] = str(path)
    return environ.get(PROFILE_VARIABLE, "")


def claim_domain(environ=None):
    """Hold a free ``ROS_DOMAIN_ID`` for the life of this process and export it.

    The search starts after the id the previous claim on this machine took (a counter
    file beside the locks, read and advanced under its own lock), so a claim gets a
    domain other than the one just given back while any other is free: nodes of an
    earlier run (still in DDS discovery caches for a while after they stopped) are then
    never met. Each id is held by an exclusive advisory lock (``flock``) on its own file
    until :func:`release_domain` or the process' end, so two runs never share one.
    Children inherit it through the environment. Returns the id.

    Raises
    ------
    RuntimeError
        Every id of the range is held.
    """
    environ = os.environ if environ is None else environ
    os.makedirs(_LOCK_DIR, exist_ok=True)
    ids = list(_DOMAIN_RANGE)
    try:
        counter = open(os.open(os.path.join(_LOCK_DIR, _COUNTER), os.O_RDWR | os.O_CREAT, 0o666),
                       "r+")
    except OSError:     # e.g. another user's file: start anywhere, the locks still decide
        counter = None
    with counter if counter is not None else contextlib.nullcontext():
        text = ""
        if counter is not None:
            fcntl.flock(counter, fcntl.LOCK_EX)   # one claim at a time on this machine
            text = counter.read().strip()
        start = int(text) % len(ids) if text.isdigit() else random.randrange(len(ids))
        for k in range(len(ids)):
            domain = ids[(start + k) % len(ids)]
            fh = open(os.path.join(_LOCK_DIR, f"{domain}.lock"), "w")
            try:
                fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                fh.close()
                continue
            if counter is not None:
                counter.seek(0)
                counter.truncate()
                counter.write(str((start + k + 1) % len(ids)))
                counter.flush()
            _held[domain] = fh
            environ["ROS_DOMAIN_ID"] = str(domain)
            return domain
    raise RuntimeError(f"no free ROS_DOMAIN_ID in {_DOMAIN_RANGE} (all locked in {_LOCK_DIR})")


def release_domain(domain):
    """Give back a domain id claimed by :func:`claim_domain` in this process."""
    fh = _held.pop(domain, None)
    if fh is not None:
        fh.close()


def _release_all():
    """At exit: close the lock files still held (the locks go with the process anyway;
    closing them keeps the interpreter's shutdown free of unclosed-file warnings)."""
    for domain in list(_held):
        release_domain(domain)


atexit.register(_release_all)


def apply_for_run(environ=None, network=None):
    """:func:`apply`, the service profile and a fresh per-run domain id (demos, tests,
    benchmarks)."""
    mode = apply(environ, network)
    use_service_profile(environ)
    return mode, claim_domain(environ)


def child_env(environ=None):
    """The environment for a child process of ours: this one's (loopback, domain id), minus
    the ROS wheels' bootstrap marker, so the child sets its own library paths up."""
    env = dict(os.environ if environ is None else environ)
    env.pop("_ROS_WHEELS_BOOTSTRAP_COMPLETE", None)
    return env
