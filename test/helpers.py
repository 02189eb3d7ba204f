"""Helpers the tests share (imported by conftest.py and test modules; no test lives here)."""

import contextlib
import math
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from zvshape_ros import names
from zvshape_ros.suite.launcher import spawn, stop_processes
from zvshape_ros.nodes.suite_time import wait_until

REPO = Path(__file__).resolve().parent.parent
#: `make soak` sets this: the long versions of the fuzz and many-clients tests
SOAK = os.environ.get("ZVSHAPE_SOAK", "") not in ("", "0")
GOAL_FIELDS = ("settle_time", "skip_recording", "bag_name")
#: Every node of the suite, in the order the tests start them (the player last: it takes
#: its hold position from the rig).
ALL_NODES = ("shaper", "rig_simulator", "evaluator", "recorder", "player")

# The suite's names as the nodes of the default namespace resolve them (/zvshape/gyro, ...):
# what the tests find in the graph and in the bags of a suite started without a namespace.
CARRIAGE = names.resolve(names.CARRIAGE_TOPIC)
EVENT = names.resolve(names.EVENT_TOPIC)
EXECUTE = names.resolve(names.EXECUTE_ACTION)
GYRO = names.resolve(names.GYRO_TOPIC)
PLANNED = names.resolve(names.LEGACY_TRAJECTORY_TOPIC)
PLAN_SRV = names.resolve(names.PLAN_SERVICE)
PLAN_T = names.resolve(names.PLAN_TOPIC)
REPORT = names.resolve(names.REPORT_TOPIC)
REQUEST = names.resolve(names.LEGACY_REQUEST_TOPIC)
RIG_STATS = names.resolve(names.RIG_STATS_TOPIC)
SETPOINTS = names.resolve(names.SETPOINT_TOPIC)
THETA = names.resolve(names.THETA_TOPIC)


def wait_for(predicate, timeout, period=0.02):
    """Poll ``predicate`` on a steady clock until true or ``timeout`` seconds pass."""
    return wait_until(predicate, timeout, lambda: time.sleep(period))


def install_prefix():
    """Where zvshape_ros is installed: the first AMENT_PREFIX_PATH entry whose ament index
    has it (as ``ros2 run`` looks; a colcon workspace's install/zvshape_ros), else the venv."""
    for entry in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        if entry and (Path(entry) / "share/ament_index/resource_index/packages/zvshape_ros").is_file():
            return Path(entry)
    return Path(sys.prefix)


def executable(name):
    """Path of an installed node executable, where ``ros2 run zvshape_ros NAME`` looks."""
    return install_prefix() / "lib" / "zvshape_ros" / name


def ros_args(params):
    """``--ros-args -p k:=v ...`` for a dict of parameters ([] if empty)."""
    out = []
    for key, value in params.items():
        out += ["-p", f"{key}:={str(value).lower() if isinstance(value, bool) else value}"]
    return ["--ros-args", *out] if out else []


class NodeProcess:
    """A node executable in its own process group; stopped with SIGINT, then SIGKILL.

    ``env``: variables to set (a value None removes one) on top of the test's environment.
    """

    def __init__(self, name, *args, log_dir, env=None, nice=0):
        self.name, self.args = name, args
        self.log_path = Path(log_dir) / f"{name}-{time.monotonic_ns()}.log"
        self._log = open(self.log_path, "w")
        environ = dict(os.environ)
        for key, value in (env or {}).items():
            if value is None:
                environ.pop(key, None)
            else:
                environ[key] = value
        self.proc = spawn([str(executable(name)), *map(str, args)], self._log, environ, nice)

    @property
    def pid(self):
        return self.proc.pid

    def alive(self):
        return self.proc.poll() is None

    def output(self):
        if not self._log.closed:
            self._log.flush()
        return self.log_path.read_text(errors="replace")

    def kill(self):
        """SIGKILL the process group (as a crash would); returns the exit code."""
        os.killpg(self.proc.pid, signal.SIGKILL)
        self.proc.wait(10)
        self._log.close()
        return self.proc.returncode

    def stop(self, timeout=10.0):
        """SIGINT the process group; return the exit code (SIGKILL after ``timeout``)."""
        code, = stop_processes([self.proc], timeout)
        if not self._log.closed:
            self._log.close()
        return code


def spin_until(node, predicate, timeout):
    """Spin the test node's executor until ``predicate()`` is true or ``timeout`` passes."""
    return bool(wait_until(predicate, timeout,
                           lambda: node.executor_for_test.spin_once(timeout_sec=0.05)))


def wait_future(node, future, timeout):
    """Spin until ``future`` is done; return its result or fail the test with a reason."""
    if not spin_until(node, future.done, timeout):
        pytest.fail(f"no answer within {timeout} s")
    return future.result()


def goal_from(**fields):
    """An ``ExecuteMove.Goal``: MoveRequest fields and the goal's own ones as keywords."""
    from zvshape_interfaces.action import ExecuteMove

    goal = ExecuteMove.Goal()
    for key, value in fields.items():
        setattr(goal if key in GOAL_FIELDS else goal.move, key, value)
    return goal


class Busy:
    """``n`` busy-loop processes (the loaded CI machine), stopped on exit."""

    def __init__(self, n=2):
        self.n = n
        self.procs = []

    def __enter__(self):
        self.procs = [subprocess.Popen([sys.executable, "-S", "-c", "while True: pass"],
                                       env={"PATH": os.environ.get("PATH", "")})
                      for _ in range(self.n)]
        return self

    def __exit__(self, *exc):
        for p in self.procs:
            p.kill()
            p.wait(5)
        return False


def finite(x):
    return x is not None and math.isfinite(x)


@contextlib.contextmanager
def tmpfs(folder, size):
    """A real small filesystem (tmpfs of ``size``, e.g. "2m") mounted on ``folder``, so
    ENOSPC happens for real. The tests run as root here; if mounting is refused the test
    fails with the reason (it is not skipped)."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(folder)],
                          capture_output=True, text=True)
    if done.returncode:
        pytest.fail(f"the full-disk tests need a small tmpfs and `mount -t tmpfs` failed (run the "
                    f"tests as root, or in a container with CAP_SYS_ADMIN): {done.stderr.strip()}")
    try:
        yield folder
    finally:
        if subprocess.run(["umount", str(folder)]).returncode:
            subprocess.run(["umount", "-l", str(folder)])


class SuiteUnderTest:
    """The node suite in separate processes and the test node's clients of it.

    ``namespace`` given: every node is started with ``-r __ns:=<namespace>`` and the
    clients use the names resolved in it; None: the nodes' own default namespace.
    """

    def __init__(self, start_node, ros_node, tmp_path, namespace=None):
        from rclpy.action import ActionClient

        from zvshape_interfaces.action import ExecuteMove
        from zvshape_interfaces.srv import PlanMove
        from zvshape_ros import names
        from zvshape_ros.nodes import qos

        self._start_node, self.node, self.tmp = start_node, ros_node, tmp_path
        # each suite on its own clock (its lockstep rig's), in its namespace
        self.remap = ["-r", names.CLOCK_REMAP] + (
            [] if namespace is None else ["-r", f"__ns:={names.namespace(namespace)}"])
        self.namespace = names.namespace(namespace)
        self.bag_root = tmp_path / "bags"
        self.procs, self.args = {}, {}
        self.clock = "lockstep"
        self.action = ActionClient(ros_node, ExecuteMove, self.name(names.EXECUTE_ACTION),
                                   **qos.action_client_profiles())
        self.plan_client = ros_node.create_client(PlanMove, self.name(names.PLAN_SERVICE),
                                                  qos_profile=qos.SERVICE_QOS)

    def name(self, relative):
        """A name of the suite, resolved in its namespace (``/zvshape/gyro``)."""
        from zvshape_ros import names

        return names.resolve(relative, self.namespace)

    def start(self, rig="ideal", nodes=ALL_NODES, clock="lockstep", serve_timeout=60.0,
              **overrides):
        """Start ``nodes``; ``overrides`` maps a node name to its extra parameters; wait up
        to ``serve_timeout`` [s] for each to serve."""
        from zvshape_ros.suite.launcher import params_file, run_parameters

        self.clock = clock
        base = run_parameters(rig, clock, self.bag_root)
        base.setdefault("rig_simulator", {})["publish_truth"] = True
        base.setdefault("player", {})["settle_time"] = 1.5
        for name in nodes:
            params = {**base.get(name, {}), **overrides.get(name, {})}
            self.args[name] = ["--ros-args", "--params-file", str(params_file()),
                               *ros_args(params)[1:], *self.remap]
            self.launch(name)
        for name in nodes:
            self.wait_serving(name, serve_timeout)
        return self

    def launch(self, name, *extra):
        from zvshape_ros.suite.launcher import nice_for

        self.procs[name] = self._start_node(name, *self.args[name], *extra,
                                            nice=nice_for(name, self.clock))
        return self.procs[name]

    def wait_serving(self, name, timeout=60.0):
        """Wait until the (re)started ``name`` serves and the test node sees it (a dead
        server's entry can linger in the graph for its lease: the log line is the proof)."""
        ready = {"player": self.action.server_is_ready,
                 "shaper": self.plan_client.service_is_ready,
                 "evaluator": lambda: True,              # the evaluator: its first log line
                 "rig_simulator": lambda: True}.get(name)  # the rig: its first log line
        if ready is None:
            return
        proc = self.procs[name]
        line = {"evaluator": "integrating", "rig_simulator": "rig '"}.get(name, "serving")
        assert spin_until(self.node, lambda: line in proc.output() and ready(), timeout), \
            proc.output()

    def send(self, feedback=None, **fields):
        """Send a goal; return its handle (``feedback`` collects the feedback messages)."""
        cb = None if feedback is None else (lambda fb: feedback.append(fb.feedback))
        return wait_future(self.node, self.action.send_goal_async(goal_from(**fields),
                                                                  feedback_callback=cb), 20.0)

    def execute(self, timeout=60.0, cancel_after=None, **fields):
        """One goal to its end: (status, result, feedback)."""
        feedback = []
        handle = self.send(feedback, **fields)
        assert handle.accepted, "goal rejected"
        result_future = handle.get_result_async()
        if cancel_after is not None:
            assert spin_until(self.node, lambda: feedback and feedback[-1].progress >= cancel_after,
                              30.0), "the move never reached the cancel point"
            wait_future(self.node, handle.cancel_goal_async(), 10.0)
        response = wait_future(self.node, result_future, timeout)
        return response.status, response.result, feedback

    def plan(self, timeout=20.0, **fields):
        from zvshape_interfaces.srv import PlanMove

        request = PlanMove.Request()
        for key, value in fields.items():
            setattr(request.move, key, value)
        return wait_future(self.node, self.plan_client.call_async(request), timeout)


# ---------------------------------------------------------------------------- synthetic bags
# A pendulum whose angle is known in closed form (the oracle of the analysis tests), written
# with BagRecorder; and the example bags recorded with the real node suite.

EXAMPLES = sorted(p for p in (REPO / "bags" / "examples").glob("*") if (p / "metadata.yaml").is_file())
T0 = 1_700_000_000  # [s] epoch of the synthetic bags
FD, ZETA, AMP = 1.42, 0.15, 0.05  # synthetic pendulum: f_d [Hz], zeta, amplitude [rad]
START, TF = 1.0, 0.76  # move start [s after the first sample], t_f [s]


def theta_true(t):
    """Closed-form angle: at rest before the move end, then a free decaying swing."""
    w = 2 * math.pi * FD
    s = w * ZETA / math.sqrt(1 - ZETA ** 2)
    tau = np.clip(t - START - TF, 0.0, None)
    return np.where(t > START + TF, AMP * np.exp(-s * tau) * np.sin(w * tau), 0.0)


def rate_true(t, amp=AMP, tf=TF, bump=0.0):
    """Rate of the synthetic pendulum: a swing ``bump sin^2(pi tau / t_f)`` during the move
    (peak ``bump`` at t_f / 2), then the free decaying swing of amplitude ``amp`` from t_f."""
    w = 2 * math.pi * FD
    s = w * ZETA / math.sqrt(1 - ZETA ** 2)
    tau = np.clip(t - START - tf, 0.0, None)
    free = np.where(t > START + tf, amp * np.exp(-s * tau) * (w * np.cos(w * tau) - s * np.sin(w * tau)), 0.0)
    during = (t >= START) & (t <= START + tf)
    return free + np.where(during, bump * math.pi / tf * np.sin(2 * math.pi * (t - START) / tf), 0.0)


STARTED_EV, FINISHED, CANCELLED, ABORTED, STOPPED = 1, 2, 3, 4, 5  # MoveEvent constants
HOLD, PREROLL, MOVING, STOP = 0, 1, 2, 3  # Setpoint.phase


def make_bag(root, *, seconds=6.0, events=True, drop=(), gyro_type="sensor_msgs/msg/Imu",
             name="synthetic", gyro_topic=None, bias=0.01, amp=AMP, noise=0.0, move_id=1,
             end_event=FINISHED, tf=TF, planned_tf=None, stop_time=math.nan, reason="",
             bump=0.0, plan=False, preroll=0.5, custom_data=None, abandon=False, namespace=None,
             suites=None):
    """A bag with a 1 kHz gyro (Imu, rate on z), carriage JointState, setpoints and events.

    ``drop`` is a (t_lo, t_hi) span [s] with no gyro message (a gap); ``amp`` the swing
    [rad]; ``noise`` the std of white gyro noise [rad/s] (seeded).

    The move starts at START: a pre-roll of ``preroll`` s before it (setpoints of phase
    PREROLL with the move id), then ``tf`` s of phase MOVE (STOP from ``stop_time`` on),
    its STARTED event (duration ``planned_tf``, default ``tf``) and, unless ``end_event``
    is None, its terminal event at START + tf (duration ``tf``). ``plan`` adds its
    MovePlan. Every stream ends after ``seconds``. ``abandon``: the recorder is left
    unclosed and the bag is what a SIGKILL leaves (a copy taken after a flush); the
    BagRecorder is then closed in a copy of its own.

    The suite's topics are resolved in ``namespace`` (default /zvshape); ``gyro_topic``
    (default the suite's) may name another. ``suites``: a dict namespace -> amplitude
    writes one such suite (the same move, its own swing amplitude) under each namespace
    into the same bag, as a recorder of several rigs would.
    """
    if suites:
        streams = [(ns, a) for ns, a in suites.items()]
    else:
        streams = [(namespace, amp)]
    from zvshape_ros.bag import types as bags
    from zvshape_ros.bag.writer import BagRecorder

    store = bags.typestore()
    T = store.types
    n = int(seconds * 1000)
    t = np.arange(n) * 1e-3
    planned_tf = tf if planned_tf is None else planned_tf

    def hdr(i):
        return T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](
            sec=T0 + i // 1000, nanosec=(i % 1000) * 1_000_000), frame_id="gyro")
    v3, q = T["geometry_msgs/msg/Vector3"], T["geometry_msgs/msg/Quaternion"]
    cov = np.zeros(9)
    jitter = noise * np.random.default_rng(1).standard_normal(n)
    rates = [rate_true(t, a, tf, bump) + bias + jitter for _, a in streams]  # each its own swing
    topics = {}
    for ns, _ in streams:
        topics[names.resolve(gyro_topic or names.GYRO_TOPIC, ns)] = gyro_type
        topics[names.resolve(names.CARRIAGE_TOPIC, ns)] = bags.JOINT_STATE
        topics[names.resolve(names.SETPOINT_TOPIC, ns)] = bags.SETPOINT
        if events:
            topics[names.resolve(names.EVENT_TOPIC, ns)] = "zvshape_interfaces/msg/MoveEvent"
        if plan:
            topics[names.resolve(names.PLAN_TOPIC, ns)] = bags.PLAN
    # offered QoS as the suite's recorder stores it: the plan latched
    topics = [(k, v, {"durability": "transient_local", "depth": 1} if k.endswith("move_plan") else None)
              for k, v in topics.items()]
    pos = np.clip((t - START) / tf, 0, 1) * 0.16
    i_start, i_end = int(round(START * 1000)), int(round((START + tf) * 1000))
    i_stop = int(round((START + stop_time) * 1000)) if math.isfinite(stop_time) else n + 1
    rec = BagRecorder(root, name, topics, custom_data=custom_data)
    if plan:
        req = T["zvshape_interfaces/msg/MoveRequest"](
            distance=0.16, velocity_change=0.0, duration=planned_tf, unshaped_duration=0.0,
            method="proposed", unshaped="versine", use="velocity", mode_frequencies=np.array([FD]),
            damping_ratios=np.array([ZETA]), oat_delay=0.0, sample_rate=1000.0, start_position=0.0)
        dur = T["builtin_interfaces/msg/Duration"]
        pts = [T["trajectory_msgs/msg/JointTrajectoryPoint"](
            positions=np.array([x]), velocities=np.array([0.0]), accelerations=np.array([0.0]),
            effort=np.zeros(0), time_from_start=dur(sec=int(tt), nanosec=int(round((tt % 1) * 1e9))))
            for tt, x in ((0.0, 0.0), (planned_tf, 0.16))]
        traj = T["trajectory_msgs/msg/JointTrajectory"](header=hdr(0), joint_names=["carriage"], points=pts)
        for ns, _ in streams:
            rec.write_message(names.resolve(names.PLAN_TOPIC, ns), T0 * 10**9, T[bags.PLAN](
                header=hdr(0), move_id=move_id, request=req, trajectory=traj,
                mode_frequencies=np.array([FD]), damping_ratios=np.array([ZETA]),
                predicted_peak=0.0, predicted_residual=0.0))
    for i in range(n):
        log = (T0 * 1000 + i) * 1_000_000 + 200_000
        for (ns, _), rate in zip(streams, rates):
            _write_sample(rec, T, ns, i, log, rate, t, pos, drop, gyro_type, gyro_topic, hdr, q,
                          v3, cov, i_start, i_end, i_stop, preroll, move_id, tf, planned_tf,
                          events, end_event, stop_time, reason)
    if abandon:  # what a SIGKILL leaves: the flushed chunks, no summary, no metadata.yaml
        rec.flush(force=True)
        killed = shutil.copytree(rec.path, Path(root) / (rec.path.name + "_killed"))
        rec.close()
        shutil.rmtree(rec.path)
        return killed
    rec.close()
    return rec.path


def _write_sample(rec, T, ns, i, log, rate, t, pos, drop, gyro_type, gyro_topic, hdr, q, v3, cov,
                  i_start, i_end, i_stop, preroll, move_id, tf, planned_tf, events, end_event,
                  stop_time, reason):
    """Sample ``i`` of every stream of the suite in namespace ``ns`` (for :func:`make_bag`)."""
    from zvshape_ros.bag import types as bags

    if not (drop and drop[0] <= t[i] < drop[1]):
        if gyro_type == bags.IMU:
            msg = T[bags.IMU](header=hdr(i), orientation=q(x=0.0, y=0.0, z=0.0, w=1.0),
                              orientation_covariance=cov,
                              angular_velocity=v3(x=0.0, y=0.0, z=float(rate[i])),
                              angular_velocity_covariance=cov,
                              linear_acceleration=v3(x=0.0, y=0.0, z=9.81),
                              linear_acceleration_covariance=cov)
        else:
            msg = T[gyro_type](header=hdr(i), name=["x"], position=np.array([rate[i]]),
                               velocity=np.zeros(0), effort=np.zeros(0))
        rec.write_message(names.resolve(gyro_topic or names.GYRO_TOPIC, ns), log, msg)
    rec.write_message(names.resolve(names.CARRIAGE_TOPIC, ns), log, T[bags.JOINT_STATE](
        header=hdr(i), name=["carriage"], position=np.array([pos[i]]),
        velocity=np.array([0.0]), effort=np.zeros(0)))
    moving = i_start <= i <= i_end
    phase = (STOP if i >= i_stop else MOVING) if moving else (
        PREROLL if i_start - preroll * 1000 <= i < i_start else HOLD)
    rec.write_message(names.resolve(names.SETPOINT_TOPIC, ns), log, T[bags.SETPOINT](
        header=hdr(i), seq=i, move_id=move_id if phase != HOLD else 0,
        move_sample=i - i_start if moving else 0, phase=phase, position=float(pos[i]),
        velocity=0.16 / tf if moving else 0.0, acceleration=0.0, last=i == i_end))
    kind = STARTED_EV if i == i_start else (end_event if i == i_end else None)
    if events and kind:
        stats = T["zvshape_interfaces/msg/SetpointStats"](
            planned=int(planned_tf * 1000) + 1, sent=i_end - i_start + 1, late=0, missed=0,
            received=0, missing=0, mean_period=1e-3, p99_period_error=0.0, max_lateness=0.0)
        rec.write_message(names.resolve(names.EVENT_TOPIC, ns), log, T["zvshape_interfaces/msg/MoveEvent"](
            header=hdr(i_start), move_id=move_id, event=kind, start_seq=i_start,
            method="proposed", duration=planned_tf if kind == STARTED_EV else tf,
            start_position=0.0, distance=0.16, settle_time=3.0,
            stop_time=stop_time if kind != STARTED_EV else math.nan,
            message=reason if kind != STARTED_EV else "", setpoint_stats=stats))
