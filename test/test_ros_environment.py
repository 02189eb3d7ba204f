"""The node executables obey the user's ROS environment; the harnesses confine (issue 10 §1).

Observables, all on loopback (nothing here sends a packet to any other interface):

- discovery range: a node started with ``ROS_AUTOMATIC_DISCOVERY_RANGE=OFF`` is not
  discovered by a LOCALHOST client on the same domain, while one started with LOCALHOST
  is (before, ``run_node`` replaced OFF with LOCALHOST and both were found);
- static peers: a node started with ``ROS_STATIC_PEERS=127.0.0.2`` sends its RTPS
  participant announcements to 127.0.0.2 (seen with a packet socket on ``lo``); before,
  ``run_node`` dropped the variable and nothing went there;
- a harness (``zvshape launch``) started in the same environment confines its nodes:
  LOCALHOST (they are discovered), no static peers (nothing goes to 127.0.0.2);
- the per-run domain ids (``rosenv.claim_domain``, no node started): each claim gets
  another id than the one given back before it, never one another process holds, leaves
  no unclosed lock file at exit, and the verbs that start no ROS claim none.
"""

import os
import signal
import socket
import struct
import subprocess
import sys
import threading
import time

import pytest

from helpers import EXAMPLES, REPO, spin_until, wait_for
from zvshape_ros import names, rosenv

PEER = "127.0.0.2"   # a loopback address: announcements to it never leave the machine
_ETH_P_ALL = 0x0003


class LoopbackCapture:
    """RTPS datagrams sent on ``lo`` to ``PEER`` (a packet socket, as tcpdump uses; the
    tests run as root). ``packets`` holds (destination port, payload starts with RTPS)."""

    def __init__(self):
        self.packets = []
        self._stop = threading.Event()

    def __enter__(self):
        try:
            self.sock = socket.socket(socket.AF_PACKET, socket.SOCK_RAW, socket.htons(_ETH_P_ALL))
        except PermissionError as err:
            pytest.fail(f"the static-peer test watches loopback with a packet socket, which "
                        f"needs root or CAP_NET_RAW: {err}")
        self.sock.bind(("lo", 0))
        self.sock.settimeout(0.2)
        self.thread = threading.Thread(target=self._read, daemon=True)
        self.thread.start()
        return self

    def _read(self):
        peer = socket.inet_aton(PEER)
        while not self._stop.is_set():
            try:
                frame = self.sock.recv(65535)
            except socket.timeout:
                continue
            ip = frame[14:]   # lo frames carry an (all-zero) Ethernet header
            if len(ip) < 28 or ip[0] >> 4 != 4 or ip[9] != 17 or ip[16:20] != peer:
                continue
            udp = ip[(ip[0] & 0x0F) * 4:]
            port, = struct.unpack_from("!H", udp, 2)
            self.packets.append((port, udp[8:12] == b"RTPS"))

    def rtps(self, domain=None):
        """The RTPS datagrams; of ``domain``'s ports only (7400 + 250 d ..., RTPS 9.6.1.1)
        if given: a second test run beside this one announces to the same peer on its own
        domain."""
        lo = None if domain is None else 7400 + 250 * int(domain)
        return [p for p in self.packets if p[1] and (lo is None or lo <= p[0] < lo + 250)]

    def __exit__(self, *exc):
        self._stop.set()
        self.thread.join(2.0)
        self.sock.close()
        return False


def _plan_client(ros_node, ns):
    from zvshape_interfaces.srv import PlanMove

    from zvshape_ros.nodes import qos
    return ros_node.create_client(PlanMove, names.resolve(names.PLAN_SERVICE, ns),
                                  qos_profile=qos.SERVICE_QOS)


@pytest.mark.ros
def test_a_node_obeys_the_discovery_range_it_is_started_with(start_node, ros_node):
    assert os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"   # the test's client
    off = start_node("shaper", "--ros-args", "-r", "__ns:=/range_off",
                     env={"ROS_AUTOMATIC_DISCOVERY_RANGE": "OFF"})
    on = start_node("shaper", "--ros-args", "-r", "__ns:=/range_localhost",
                    env={"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"})
    seen_off, seen_on = _plan_client(ros_node, "range_off"), _plan_client(ros_node, "range_localhost")
    assert spin_until(ros_node, lambda: "serving" in off.output() and "serving" in on.output(),
                      120.0), off.output() + on.output()
    assert spin_until(ros_node, seen_on.service_is_ready, 60.0), "the LOCALHOST node was not found"
    # discovery works (the other one was found); the OFF one stays unseen
    # (its names may still show in the graph: Fast DDS learns of a participant that
    # answers our announcements, but it matches no endpoint of ours: no reply ever comes)
    assert not spin_until(ros_node, seen_off.service_is_ready, 5.0), \
        "a node started with ROS_AUTOMATIC_DISCOVERY_RANGE=OFF was discovered"
    assert off.alive()


@pytest.mark.ros
def test_a_node_keeps_the_static_peers_it_is_started_with(start_node, ros_domain):
    with LoopbackCapture() as cap:
        node = start_node("shaper", env={"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
                                         "ROS_STATIC_PEERS": PEER})
        assert wait_for(lambda: "serving" in node.output(), 120.0), node.output()
        assert wait_for(lambda: cap.rtps(ros_domain), 15.0), (
            f"no RTPS datagram to the static peer {PEER} (ROS_STATIC_PEERS dropped?); "
            f"seen {cap.packets[:5]}")
    # the participant announcements of domain d go to 7400 + 250 d + 10 + 2 i (RTPS 9.6.1.1)
    base = 7400 + 250 * ros_domain + 10
    assert all(p >= base and (p - base) % 2 == 0 for p, _ in cap.rtps(ros_domain)), \
        cap.rtps(ros_domain)[:5]


@pytest.mark.ros
def test_zvshape_launch_confines_what_it_starts_whatever_the_environment(ros_node, ros_domain,
                                                                          tmp_path):
    env = rosenv.child_env()
    env.update(ROS_AUTOMATIC_DISCOVERY_RANGE="OFF", ROS_STATIC_PEERS=PEER)
    env.pop("ZVSHAPE_NETWORK", None)   # the default: loopback
    client = _plan_client(ros_node, "crane_a")
    with LoopbackCapture() as cap:
        launch = subprocess.Popen([sys.executable, "-m", "zvshape_ros.cli", "launch", "--nodes",
                                   "shaper", "--no-respawn", "--domain", str(ros_domain),
                                   "--namespace", "crane_a"],
                                  env=env, cwd=tmp_path, stdout=subprocess.PIPE,
                                  stderr=subprocess.STDOUT, text=True, start_new_session=True)
        try:
            # LOCALHOST, not OFF: found, in the namespace asked for
            assert spin_until(ros_node, client.service_is_ready, 120.0), "the launched shaper was not found"
            time.sleep(3.0)   # announcements go out every few seconds: room for one to a peer
        finally:
            os.killpg(launch.pid, signal.SIGINT)
            output, _ = launch.communicate(timeout=30)
    assert "in /crane_a on ROS_DOMAIN_ID=" in output, output
    assert not cap.rtps(ros_domain), \
        f"the launched node announced itself to {PEER}: {cap.rtps(ros_domain)[:5]}"


# ------------------------------------------------------------ per-run domain ids

def _in_child(code, env=None, **kw):
    """Run Python ``code`` in a fresh process of this venv, from the source tree."""
    return subprocess.run([sys.executable, "-X", "dev", "-c", code], env=env or rosenv.child_env(),
                          cwd=REPO, capture_output=True, text=True, timeout=120, **kw)


def test_each_claim_gets_another_domain_than_the_one_given_back():
    # a test's domain is given back at its end and the next test claims one: the nodes of
    # the first (in DDS discovery caches for a while) must not be met by the second
    got = []
    for _ in range(5):
        domain = rosenv.claim_domain({})
        rosenv.release_domain(domain)
        got.append(domain)
    assert len(set(got)) == len(got), f"claims in a row got {got}"
    # the next claim, in another process, again another one
    child = _in_child("from zvshape_ros import rosenv; print(rosenv.claim_domain({}))")
    assert child.returncode == 0, child.stderr
    assert int(child.stdout) not in got, (got, child.stdout)


def test_a_claim_never_gets_a_domain_another_process_holds():
    holder = subprocess.Popen([sys.executable, "-c", "import sys; from zvshape_ros import rosenv; "
                               "print(rosenv.claim_domain({}), flush=True); sys.stdin.read()"],
                              env=rosenv.child_env(), cwd=REPO, stdin=subprocess.PIPE,
                              stdout=subprocess.PIPE, text=True)
    try:
        held = int(holder.stdout.readline())
        # point the machine's next claim at the held id: the search must pass over it
        with open(os.path.join(rosenv._LOCK_DIR, rosenv._COUNTER), "w") as counter:
            counter.write(str(list(rosenv._DOMAIN_RANGE).index(held)))
        mine = rosenv.claim_domain({})
        rosenv.release_domain(mine)
    finally:
        holder.communicate("", timeout=30)
    assert mine != held


def test_a_claim_leaves_no_unclosed_lock_file_at_exit():
    # the lock is held until the process ends; its file closed at exit, not left to the
    # interpreter's shutdown (a ResourceWarning under -X dev)
    child = _in_child("from zvshape_ros import rosenv; rosenv.claim_domain({})")
    assert child.returncode == 0 and "ResourceWarning" not in child.stderr, child.stderr


def test_verbs_that_start_no_ros_claim_no_domain(tmp_path):
    env = rosenv.child_env()
    env["TMPDIR"] = str(tmp_path)        # where a claim would make its lock folder
    for args in (["analyze", str(EXAMPLES[0]), "--quiet"],
                 ["plan", "--method", "zv", "--distance", "0.1", "--duration", "1.0",
                  "--mode", "1.0", "0.1"]):
        child = subprocess.run([sys.executable, "-X", "dev", "-m", "zvshape_ros.cli", *args],
                               env=env, cwd=REPO, capture_output=True, text=True, timeout=120)
        assert child.returncode == 0, child.stderr
        assert "ResourceWarning" not in child.stderr, child.stderr
        assert not (tmp_path / os.path.basename(rosenv._LOCK_DIR)).exists(), \
            f"zvshape {args[0]} claimed a ROS domain"
