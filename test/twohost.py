"""The node suite deployed on the two "hosts" of :mod:`netns` (the two-host tests' harness).

:class:`Deployment` starts each node executable inside the host it is placed on, with the
ROS environment of that host and the suite's parameters, runs the user's client
(``twohost_client.py``) on a host, and stops everything at the end. A node's output goes
to ``<tmp>/<host>-<node>.log``.
"""

import json
import queue
import subprocess
import sys
import threading
import time
from pathlib import Path

from helpers import ros_args
from netns import PacketCounter
from zvshape_ros import names
from zvshape_ros.suite.launcher import (_die_with_parent, child_setup, nice_for, params_file,
                                        run_parameters, stop_processes)

HERE = Path(__file__).resolve().parent
#: The two splits of the suite a user would choose (node -> host); the client runs on the
#: station in both.
SPLITS = {
    # the 1 kHz setpoint stream crosses the link
    "stream-across": {"shaper": "station", "recorder": "station", "player": "station",
                      "rig_simulator": "rig", "evaluator": "rig"},
    # the stream stays on the rig; plans, bags and the action cross the link
    "stream-local": {"shaper": "station", "recorder": "station", "player": "rig",
                     "rig_simulator": "rig", "evaluator": "rig"},
    # the reference: every node on one host
    "single-host": {"shaper": "station", "recorder": "station", "player": "station",
                    "rig_simulator": "station", "evaluator": "station"},
}
ORDER = ("shaper", "rig_simulator", "evaluator", "recorder", "player")


def executable(name):
    return Path(sys.prefix) / "lib" / "zvshape_ros" / name


class Client:
    """``twohost_client.py`` running on a host; its JSON lines are read by a thread."""

    def __init__(self, host, env, moves, marks=(), log=None):
        cmd = host.command([sys.executable, str(HERE / "twohost_client.py"), json.dumps(moves),
                            "--marks", *map(str, marks)])
        self.proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=log,
                                     text=True, start_new_session=True,
                                     preexec_fn=_die_with_parent)
        self.lines = queue.Queue()
        self.seen = []
        self._thread = threading.Thread(target=self._read, daemon=True)
        self._thread.start()

    def _read(self):
        for line in self.proc.stdout:
            try:
                self.lines.put(json.loads(line))
            except ValueError:
                pass
        self.lines.put(None)

    def next(self, timeout):
        """The next JSON line (dict), or None if the client ended or said nothing in time."""
        try:
            item = self.lines.get(timeout=timeout)
        except queue.Empty:
            return None
        if item is not None:
            self.seen.append(item)
        return item

    def wait_for(self, key, timeout):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            item = self.next(max(deadline - time.monotonic(), 0.01))
            if item is None:
                return None
            if key in item or "error" in item:
                return item
        return None

    def results(self, count, timeout):
        out = []
        deadline = time.monotonic() + timeout
        while len(out) < count and time.monotonic() < deadline:
            item = self.next(max(deadline - time.monotonic(), 0.01))
            if item is None:
                break
            if "status" in item or ("error" in item and "move" in item):
                out.append(item)
        return out

    def stop(self):
        stop_processes([self.proc], 10.0)


class Deployment:
    """The suite on two hosts (``split`` names a node placement of :data:`SPLITS`)."""

    def __init__(self, hosts, split, domain, tmp, rig="ideal", clock="lockstep", overrides=None,
                 env_extra=None):
        self.hosts, self.domain, self.tmp = hosts, domain, Path(tmp)
        self.placement = SPLITS[split] if isinstance(split, str) else dict(split)
        self.bag_root = self.tmp / "bags"
        self.clock = clock
        base = run_parameters(rig, clock, self.bag_root)
        base.setdefault("rig_simulator", {})["publish_truth"] = True
        base.setdefault("player", {})["settle_time"] = 1.5
        # generous waits: the machine running the tests is shared and loaded (the defaults
        # are for a rig computer of its own): a recorder seconds behind still gets its bag whole
        base["player"].update(service_timeout=40.0, rig_wait=15.0)
        # the recorder bridges a link outage of up to player_timeout (the streams are
        # reliable with 10 s of history: the bag is repaired once the link is back); the
        # tests cut it for 1 s, the default 1 s would close the bag
        base.setdefault("recorder", {}).update(report_wait=10.0, stream_wait=25.0,
                                               player_timeout=3.0)
        if clock == "realtime":
            # a loaded 2-core machine stalls a process for 0.1 s at times: a 0.25 s latency
            # budget (default 0.05) and watchdog (default 0.05) keep such stalls from
            # changing the physics or stopping the carriage
            base["rig_simulator"].update(realtime_delay=0.25, link_timeout=0.25)
        self.params = {n: {**base.get(n, {}), **(overrides or {}).get(n, {})} for n in ORDER}
        self.env_extra = env_extra or {}
        self.procs = {}
        self.logs = {}
        self.clients = []

    def env(self, host_label, node=None):
        env = self.hosts.ros_env(self.hosts.hosts[host_label], self.domain)
        env.update(self.env_extra.get(node, {}) if node else {})
        return env

    def start(self):
        for name in ORDER:
            self.launch(name)
        player = self.procs["player"]
        deadline = time.monotonic() + 60.0
        while "serving" not in self.output("player") and time.monotonic() < deadline:
            if player.poll() is not None:
                break
            time.sleep(0.1)
        assert "serving" in self.output("player"), self.dump()
        return self

    def launch(self, name):
        host = self.hosts.hosts[self.placement[name]]
        path = self.tmp / f"{host.label}-{name}.log"
        log = open(path, "a")
        self.logs[name] = path
        cmd = host.command([executable(name), "--ros-args", "--params-file", params_file(),
                            *ros_args(self.params[name])[1:], "-r", names.CLOCK_REMAP])
        self.procs[name] = subprocess.Popen(cmd, env=self.env(host.label, name), stdout=log,
                                            stderr=subprocess.STDOUT, start_new_session=True,
                                            preexec_fn=child_setup(nice_for(name, self.clock)))
        log.close()
        return self.procs[name]

    def output(self, name):
        path = self.logs.get(name)
        return path.read_text(errors="replace") if path and path.exists() else ""

    def client(self, moves, host="station", marks=()):
        log = open(self.tmp / f"{host}-client.log", "a")
        client = Client(self.hosts.hosts[host], self.env(host), moves, marks, log)
        self.clients.append(client)
        return client

    def counters(self):
        """DDS packet counters on the veth (station end) and on the machine's eth0."""
        return {"veth": PacketCounter(self.hosts.station.ifname, self.hosts.station.netns),
                "eth0": PacketCounter("eth0")}

    def crashed(self):
        """Nodes that exited on their own, with their exit codes."""
        return {n: p.returncode for n, p in self.procs.items() if p.poll() is not None}

    def stop(self):
        for client in self.clients:
            client.stop()
        procs = [self.procs[n] for n in reversed(ORDER) if n in self.procs]
        return dict(zip(reversed([n for n in ORDER if n in self.procs]),
                        stop_processes(procs, 10.0)))

    def dump(self):
        parts = []
        for name in ORDER:
            parts.append(f"----- {self.placement.get(name)}: {name} -----\n"
                         f"{self.output(name)[-6000:]}")
        for path in sorted(self.tmp.glob("*-client.log")):
            parts.append(f"----- {path.name} -----\n{path.read_text(errors='replace')[-3000:]}")
        return "\n".join(parts)
