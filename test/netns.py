"""Two "hosts" made of network namespaces joined by a veth pair, for the two-host tests.

Each host is a network namespace with ``lo`` up and one end of a veth pair, addressed in
a private range (10.231.<k>.1/24 and .2/24); there is no route anywhere else and no
bridge to any interface of the machine, so DDS traffic between them can only cross the
veth. Each host also gets a /dev/shm of its own (a tmpfs bind-mounted over /dev/shm in
every process started on it, in a private mount namespace): processes on one host share
memory as on a real computer, processes on different hosts cannot, so Fast DDS's shared
memory transport cannot carry traffic from one "host" to the other behind the veth's
back. (Measured: with one /dev/shm for both, Fast DDS sees the other host's shared
memory segments; with private ones every sample between hosts is a UDP packet on the
veth, which :class:`PacketCounter` counts.)

Nodes find each other through the ROS environment only (:meth:`TwoHosts.ros_env`):
``ROS_DOMAIN_ID``, ``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET`` and ``ROS_STATIC_PEERS`` =
the other host's address.

Everything is created by :meth:`TwoHosts.up` and removed by :meth:`TwoHosts.down` (also
on failure; namespaces left by a killed test run are removed by the next one). The tests
run as root here; if the namespaces cannot be made, :meth:`up` raises
:class:`NetnsError` with the reason, and the tests fail with it (never skip).
"""

import ctypes
import os
import re
import socket
import struct
import subprocess
import tempfile
import threading
from pathlib import Path

PREFIX = "zvs"                # namespace and interface names start with this + our pid
CLONE_NEWNET = 0x40000000
SUBNET_BASE = "10.231"


class NetnsError(RuntimeError):
    """Network namespaces cannot be made here (not root, no ``ip``, no veth support)."""


def _run(*cmd, check=True):
    done = subprocess.run(cmd, capture_output=True, text=True)
    if check and done.returncode:
        raise NetnsError(f"`{' '.join(cmd)}` failed ({done.returncode}): "
                         f"{(done.stderr or done.stdout).strip()}")
    return done


def _pid_alive(pid):
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def remove_stale():
    """Delete namespaces left by two-host runs whose process is gone (a killed test run)."""
    done = _run("ip", "netns", "list", check=False)
    for line in done.stdout.splitlines():
        m = re.match(rf"({PREFIX}(\d+)_\w+)", line.strip())
        if m and not _pid_alive(int(m.group(2))):
            _run("ip", "netns", "delete", m.group(1), check=False)


class Host:
    """One network namespace: its name, veth interface, address and private /dev/shm."""

    def __init__(self, label, netns, ifname, address, shm):
        self.label, self.netns, self.ifname, self.address, self.shm = (
            label, netns, ifname, address, shm)

    def command(self, argv):
        """``argv`` run inside this host: its network namespace, a private mount namespace
        with this host's /dev/shm. Exec'ed all the way down (same pid), so signals sent to
        the process reach the node itself."""
        script = 'mount --bind "$0" /dev/shm && exec "$@"'
        return ["ip", "netns", "exec", self.netns, "unshare", "--mount", "--propagation",
                "private", "sh", "-c", script, str(self.shm), *map(str, argv)]

    def ip(self, *args, check=True):
        return _run("ip", "-n", self.netns, *args, check=check)

    def tc(self, *args, check=True):
        return _run("ip", "netns", "exec", self.netns, "tc", *args, check=check)


class TwoHosts:
    """The "station" and the "rig": two namespaces and a veth pair between them."""

    def __init__(self, tmp_dir=None):
        pid = os.getpid()
        self._tmp = Path(tempfile.mkdtemp(prefix="zvshape-netns-", dir=tmp_dir))
        k = 1 + pid % 250
        self.station = Host("station", f"{PREFIX}{pid}_st", f"{PREFIX}{pid}s",
                            f"{SUBNET_BASE}.{k}.1", self._tmp / "station-shm")
        self.rig = Host("rig", f"{PREFIX}{pid}_rig", f"{PREFIX}{pid}r",
                        f"{SUBNET_BASE}.{k}.2", self._tmp / "rig-shm")
        self.hosts = {"station": self.station, "rig": self.rig}
        self._mounted = []
        self._made = []

    def up(self):
        if os.geteuid() != 0:
            raise NetnsError("the two-host tests make network namespaces and need root "
                             f"(running as uid {os.geteuid()})")
        remove_stale()
        try:
            for host in (self.station, self.rig):
                _run("ip", "netns", "add", host.netns)
                self._made.append(host.netns)
            _run("ip", "link", "add", self.station.ifname, "type", "veth", "peer", "name",
                 self.rig.ifname)
            for host in (self.station, self.rig):
                _run("ip", "link", "set", host.ifname, "netns", host.netns)
                host.ip("addr", "add", f"{host.address}/24", "dev", host.ifname)
                host.ip("link", "set", "lo", "up")
                host.ip("link", "set", host.ifname, "up")
                host.shm.mkdir(parents=True)
                _run("mount", "-t", "tmpfs", "-o", "size=256m,mode=1777", "tmpfs", str(host.shm))
                self._mounted.append(host.shm)
            for host in (self.station, self.rig):
                routes = host.ip("route", "show").stdout
                if "default" in routes:
                    raise NetnsError(f"{host.netns} has a default route: {routes}")
        except Exception:
            self.down()
            raise
        return self

    def down(self):
        """Remove everything :meth:`up` made (idempotent)."""
        for host in (self.station, self.rig):
            host.tc("qdisc", "del", "dev", host.ifname, "root", check=False)
        while self._made:
            _run("ip", "netns", "delete", self._made.pop(), check=False)
        while self._mounted:
            path = self._mounted.pop()
            if _run("umount", str(path), check=False).returncode:
                _run("umount", "-l", str(path), check=False)
        subprocess.run(["rm", "-rf", str(self._tmp)])

    def __enter__(self):
        return self.up()

    def __exit__(self, *exc):
        self.down()
        return False

    def ros_env(self, host, domain_id, environ=None):
        """The ROS environment of a node on ``host``: the domain, subnet discovery and the
        other host as a static peer. Nothing else tells a node where it is."""
        env = dict(os.environ if environ is None else environ)
        other = self.rig if host is self.station else self.station
        env.update(ROS_DOMAIN_ID=str(domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE="SUBNET",
                   ROS_STATIC_PEERS=other.address, ZVSHAPE_NETWORK="rig")
        env.pop("_ROS_WHEELS_BOOTSTRAP_COMPLETE", None)
        return env

    def link(self, up):
        """Take the veth pair down (both ends, as a pulled cable) or up again."""
        for host in (self.station, self.rig):
            host.ip("link", "set", host.ifname, "up" if up else "down")

    def limit(self, rate, burst="4kb", latency="20ms"):
        """Limit the station's egress and the rig's egress with a token bucket (tbf)."""
        for host in (self.station, self.rig):
            host.tc("qdisc", "replace", "dev", host.ifname, "root", "tbf", "rate", rate,
                    "burst", burst, "latency", latency)

    def unlimit(self):
        for host in (self.station, self.rig):
            host.tc("qdisc", "del", "dev", host.ifname, "root", check=False)


# ------------------------------------------------------------------------ packet counting
# A classic BPF program, run in the kernel on every frame of one interface: accept UDP
# datagrams (IPv4 unfragmented, or IPv6 without extension headers) whose payload starts
# with the RTPS magic "RTPS", i.e. DDS packets; drop everything else. The socket is never
# read: the kernel's PACKET_STATISTICS count what the filter accepted.
_RTPS = 0x52545053
_BPF = [                         # (code, jt, jf, k); jumps count from the next instruction
    (0x28, 0, 0, 12),            # 0  ldh [12]            ethertype
    (0x15, 0, 7, 0x0800),        # 1  jeq IPv4 ? 2 : 9
    (0x30, 0, 0, 23),            # 2  ldb [23]            IPv4 protocol
    (0x15, 0, 10, 17),           # 3  jeq UDP ? 4 : 14
    (0x28, 0, 0, 20),            # 4  ldh [20]            flags + fragment offset
    (0x45, 8, 0, 0x1fff),        # 5  jset offset ? 14 : 6
    (0xb1, 0, 0, 14),            # 6  ldxb 4*([14]&0xf)   IPv4 header length
    (0x40, 0, 0, 22),            # 7  ld [x+22]           14 ethernet + 8 UDP: payload
    (0x15, 6, 5, _RTPS),         # 8  jeq "RTPS" ? 15 : 14
    (0x15, 0, 4, 0x86dd),        # 9  jeq IPv6 ? 10 : 14
    (0x30, 0, 0, 20),            # 10 ldb [20]            next header
    (0x15, 0, 2, 17),            # 11 jeq UDP ? 12 : 14
    (0x20, 0, 0, 62),            # 12 ld [62]             14 + 40 + 8: payload
    (0x15, 1, 0, _RTPS),         # 13 jeq "RTPS" ? 15 : 14
    (0x06, 0, 0, 0),             # 14 reject
    (0x06, 0, 0, 0x40000),       # 15 accept
]
SO_ATTACH_FILTER = 26
SOL_PACKET = 263
PACKET_STATISTICS = 6
ETH_P_ALL = 0x0003


def _bpf_program():
    code = b"".join(struct.pack("HBBI", *ins) for ins in _BPF)
    buf = ctypes.create_string_buffer(code)
    # struct sock_fprog { unsigned short len; struct sock_filter *filter; }
    return buf, struct.pack("HL", len(_BPF), ctypes.addressof(buf))


def _in_netns(netns, fn):
    """Run ``fn()`` in a thread that entered network namespace ``netns`` (None: ours)."""
    out = {}

    def target():
        try:
            if netns is not None:
                libc = ctypes.CDLL(None, use_errno=True)
                with open(f"/var/run/netns/{netns}") as fh:
                    if libc.setns(fh.fileno(), CLONE_NEWNET) != 0:
                        raise OSError(ctypes.get_errno(), f"setns({netns}) failed")
            out["value"] = fn()
        except BaseException as err:  # noqa: BLE001 - re-raised in the caller
            out["error"] = err

    thread = threading.Thread(target=target)
    thread.start()
    thread.join()
    if "error" in out:
        raise out["error"]
    return out["value"]


class PacketCounter:
    """Counts DDS (RTPS over UDP) packets seen on interface ``ifname`` of ``netns`` (None:
    this process's namespace), in both directions, from now on.

    The socket is bound in that namespace once (a socket keeps its namespace), filtered in
    the kernel and never read; :meth:`count` returns the packets the filter accepted.
    """

    def __init__(self, ifname, netns=None):
        self.ifname, self.netns = ifname, netns
        self._total = 0
        self._buf, prog = _bpf_program()

        def make():
            sock = socket.socket(socket.AF_PACKET, socket.SOCK_RAW, socket.htons(ETH_P_ALL))
            sock.setsockopt(socket.SOL_SOCKET, SO_ATTACH_FILTER, prog)
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 16)
            sock.bind((ifname, 0))
            return sock

        self.sock = _in_netns(netns, make)
        self.count()  # what arrived before the filter was attached does not count

    def count(self):
        """DDS packets seen since this counter was made."""
        raw = self.sock.getsockopt(SOL_PACKET, PACKET_STATISTICS, 8)
        packets, _drops = struct.unpack("II", raw)  # tp_packets includes the drops
        self._total += packets
        return self._total

    def close(self):
        self.sock.close()
