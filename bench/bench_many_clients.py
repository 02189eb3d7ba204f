"""Many client processes on one host at once: how many find the shaper and get an answer?

Each client is a process of its own (one DDS participant each, as ``zvshape plan`` is): it
starts, waits up to 60 s for the ``plan_move`` service, calls it once and waits up to
60 s for the answer. N of them start at once beside one shaper; printed per N: how many
discovered the service, how many were answered, and the slowest of each. Then the same N
clients as nodes of ONE process (one participant), the baseline of the same run, and N
processes with Fast DDS's discovery server (``fast-discovery-server`` on 127.0.0.1, every
participant a client of it: ``ROS_DISCOVERY_SERVER``), the remedy the deployment docs
name. DDS stays on this machine (loopback, a domain of its own).
"""

import json
import os
import subprocess
import sys
import time

from _smoke import size

COUNTS = size((10, 40, 100), (3,))
WAIT = size(60.0, 20.0)
SERVER_PORT = 11811 + os.getpid() % 1000


def client(n="1"):
    """``n`` clients as nodes of this process; prints one JSON line per client."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from zvshape_interfaces.srv import PlanMove
    from zvshape_ros import names
    from zvshape_ros.nodes import qos

    rclpy.init()
    ex = SingleThreadedExecutor()
    t0 = time.monotonic()
    clients = []
    for k in range(int(n)):
        node = rclpy.create_node(f"bench_client_{os.getpid()}_{k}")
        ex.add_node(node)
        clients.append(node.create_client(PlanMove, names.resolve(names.PLAN_SERVICE),
                                          qos_profile=qos.SERVICE_QOS))
    ready, answered, futures = {}, {}, {}
    request = PlanMove.Request(arrays_only=True)
    request.move.distance, request.move.duration = 0.16, 0.76
    while time.monotonic() - t0 < 2 * WAIT and len(answered) < len(clients):
        for k, c in enumerate(clients):
            if k not in ready and c.service_is_ready() and time.monotonic() - t0 < WAIT:
                ready[k] = time.monotonic() - t0
                futures[k] = c.call_async(request)
            f = futures.get(k)
            if f is not None and k not in answered and f.done() \
                    and time.monotonic() - t0 - ready[k] < WAIT:
                answered[k] = time.monotonic() - t0
        ex.spin_once(timeout_sec=0.01)
    for k in range(len(clients)):
        print(json.dumps({"ready": ready.get(k), "answered": answered.get(k)}), flush=True)
    rclpy.try_shutdown()


def one_run(env, n, processes):
    """Start the clients at once; (discovered, answered, slowest discovery, slowest answer)."""
    me = [sys.executable, __file__, "client"]
    procs = ([subprocess.Popen(me, env=env, stdout=subprocess.PIPE, text=True)
              for _ in range(n)] if processes else
             [subprocess.Popen(me + [str(n)], env=env, stdout=subprocess.PIPE, text=True)])
    rows, end = [], time.monotonic() + 2 * WAIT + 30     # one deadline for them all
    for p in procs:
        try:
            out, _ = p.communicate(timeout=max(end - time.monotonic(), 1.0))
        except subprocess.TimeoutExpired:    # a client that hangs (in its shutdown): its
            p.kill()                         # lines so far count
            out, _ = p.communicate()
        rows += [json.loads(line) for line in out.splitlines() if line.startswith("{")]
    rows += [{"ready": None, "answered": None}] * (n - len(rows))
    ready = [r["ready"] for r in rows if r["ready"] is not None]
    answered = [r["answered"] for r in rows if r["answered"] is not None]
    return len(ready), len(answered), max(ready, default=float("nan")), \
        max(answered, default=float("nan"))


def main():
    from zvshape_ros import rosenv
    from zvshape_ros.suite.launcher import node_command

    rosenv.apply_for_run()
    base = rosenv.child_env()
    server = {**base, "ROS_DISCOVERY_SERVER": f"127.0.0.1:{SERVER_PORT}"}
    print(f"{'clients':>8s} {'as':28s} {'discovered':>11s} {'answered':>9s} "
          f"{'slowest discovery / answer [s]':>31s}", flush=True)
    for label, env, processes in (("processes", base, True), ("nodes of one process", base, False),
                                  ("processes, discovery server", server, True)):
        ds = None
        if env is server:
            ds = subprocess.Popen([os.path.join(os.path.dirname(sys.executable),
                                                "fast-discovery-server"), "-i", "0", "-l",
                                   "127.0.0.1", "-p", str(SERVER_PORT)],
                                  stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        shaper = subprocess.Popen(node_command("shaper"), env=env, stdout=subprocess.DEVNULL,
                                  stderr=subprocess.DEVNULL)
        try:
            time.sleep(size(5.0, 3.0))      # the shaper's design processes start
            for n in COUNTS:
                found, answered, t_found, t_answer = one_run(env, n, processes)
                print(f"{n:8d} {label:28s} {found:6d}/{n:<4d} {answered:4d}/{n:<4d} "
                      f"{t_found:14.1f} / {t_answer:6.1f}", flush=True)
        finally:
            for p in (shaper, ds):
                if p is not None:
                    p.terminate()
                    try:
                        p.wait(10)
                    except subprocess.TimeoutExpired:
                        p.kill()
                        p.wait()


if __name__ == "__main__":
    role = sys.argv[1] if len(sys.argv) > 1 else "main"
    if role == "client":
        client(*sys.argv[2:])
    else:
        main()
