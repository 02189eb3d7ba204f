"""The lockstep rig owns the suite's clock: the stream follows it, a busy machine slows the
simulation down and never changes it.

In process: the player's stream against a simulated rig that takes its setpoints at its
own (slow, irregular) pace. Over DDS: three simulated suites on this 2-core machine at
once give every move bit for bit what the same move gives a suite that has the machine
to itself.
"""

import threading
import time

import numpy as np
import pytest

from zvshape_interfaces.msg import Setpoint
from zvshape_ros.nodes.player.stream import MoveProgram, SetpointStream
from zvshape_ros.rig.lockstep import FREE, GAP, SETPOINT, LockstepLine

PERIOD = 1_000_000


class _SlowRig:
    """A rig on its own clock: takes the stream's setpoints through a LockstepLine and
    steps ``steps_per_ms`` steps per millisecond of wall time at most (a simulation
    slower than real time); the stream publishes into it."""

    def __init__(self, start_ns, slowness):
        self.line = LockstepLine(PERIOD, start_ns, hold_wait=5.0, move_wait=5.0)
        self.clock = start_ns
        self.slowness = slowness
        self.applied, self.kinds = [], []
        self.max_lead = 0
        self._stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)

    # the publisher the stream is given
    def publish(self, msg):
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        self.max_lead = max(self.max_lead, stamp - self.clock)
        self.line.push(stamp, (msg.seq, msg.phase, msg.position), msg.phase != 0)

    def get_subscription_count(self):
        return 1

    def _run(self):
        while not self._stop.is_set():
            kind, item = self.line.take(lambda: True, stop=self._stop)
            self.kinds.append(kind)
            if kind == SETPOINT:
                self.applied.append(item)
            self.line.advance()
            self.clock = self.line.t
            # running free: at real time, as the node paces it; following: slowly
            time.sleep(0.001 if kind == FREE else self.slowness)

    def stop(self):
        self._stop.set()
        self.line.wake()
        self.thread.join(5)


@pytest.mark.parametrize("slowness", [0.003, 0.0])
def test_the_stream_follows_a_slow_clock_without_losing_or_skipping_a_sample(slowness):
    """A rig at a third of real time (and one as fast as it can step): every sample of
    the program reaches it once, in order, each on its own step, and the stream never runs
    more than its window ahead of the rig's clock."""
    rig = _SlowRig(start_ns=1_700_000_000_000_000_000, slowness=slowness)
    stream = SetpointStream(rig, clock_ns=lambda: rig.clock, follow=0.02)
    rig.thread.start()
    stream.start()
    try:
        assert stream.set_hold(0.0)
        time.sleep(0.1)
        n = 400
        prog = stream.play(MoveProgram.with_preroll(7, 0.0, 50, np.linspace(0, 0.01, n),
                                                    np.zeros(n), np.zeros(n)))
        assert prog.done.wait(30.0)
        deadline = time.monotonic() + 10      # the last window's samples reach the rig
        while sum(item[1] != Setpoint.PHASE_HOLD for item in rig.applied) < 50 + n \
                and time.monotonic() < deadline:
            time.sleep(0.01)
    finally:
        stream.close()
        rig.stop()
    moving = [item for item in rig.applied if item[1] != Setpoint.PHASE_HOLD]
    assert len(moving) == 50 + n
    assert np.array_equal([p for _, _, p in moving[50:]], np.linspace(0, 0.01, n))
    seqs = [s for s, _, _ in moving]
    assert np.all(np.diff(seqs) == 1), "a seq number was skipped"
    assert rig.line.late == 0 and GAP not in rig.kinds
    assert rig.max_lead <= 20_000_000 + PERIOD
    assert prog.missed == 0


def test_a_clock_that_ran_past_the_stream_moves_its_time_line_forward():
    """The rig ran free while the stream was silent: the stream's next stamps would be in
    the rig's past. It moves its time line past the clock, and the rig takes it up."""
    clock = [1_000_000_000]
    got = []
    ticking = threading.Event()

    def tick():                 # a simulation at real time
        while not ticking.wait(0.001):
            clock[0] += PERIOD
    ticker = threading.Thread(target=tick, daemon=True)

    class Pub:
        def publish(self, msg):
            got.append((msg.seq, msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec))

        def get_subscription_count(self):
            return 1

    stream = SetpointStream(Pub(), clock_ns=lambda: clock[0], follow=0.02)
    stream.set_hold(0.0)
    stream.start()
    ticker.start()
    try:
        deadline = time.monotonic() + 10
        while len(got) < 10 and time.monotonic() < deadline:
            time.sleep(0.01)
        first = got[0][1]
        assert first >= 1_000_000_000 + 20_000_000       # a window ahead of the clock
        jump = clock[0] + 5_000_000_000
        clock[0] = jump                                  # the rig ran 5 s ahead
        n = len(got)
        while len(got) < n + 10 and time.monotonic() < deadline:
            time.sleep(0.01)
    finally:
        ticking.set()
        stream.close()
    later = [stamp for _, stamp in got[n + 2:]]
    assert len(later) >= 8 and min(later) >= jump     # at the clock's pace again
    assert all((stamp - first) % PERIOD == 0 for _, stamp in got)   # on one grid
    assert all(b[0] > a[0] for a, b in zip(got, got[1:]))             # seq never goes back


def test_the_lockstep_line_waits_for_a_followed_stream_and_runs_free_without_one():
    line = LockstepLine(PERIOD, 0, hold_wait=0.2, move_wait=0.2)
    assert line.take(lambda: True)[0] == FREE         # no stream yet
    line.advance()
    line.push(PERIOD, "a", moving=True)
    assert line.take(lambda: True) == (SETPOINT, "a")
    line.advance()
    later = threading.Timer(0.05, lambda: line.push(2 * PERIOD, "b", moving=True))
    later.start()
    waits = []
    assert line.take(lambda: True, on_wait=lambda: waits.append(line.t)) == (SETPOINT, "b")
    assert waits == [2 * PERIOD]                      # the clock goes out before waiting
    line.advance()
    t0 = time.monotonic()
    assert line.take(lambda: True)[0] == FREE         # the stream stopped: after move_wait
    assert time.monotonic() - t0 >= 0.1
    line.push(3 * PERIOD, "c", moving=True)
    assert line.take(lambda: False) == (SETPOINT, "c")


def _move_from_rest(namespace, bag_root, log_dir, results, key):
    """Start a measured-rig suite in ``namespace``, run one move from rest, stop it."""
    from zvshape_ros.bag.run import load_run
    from zvshape_ros.suite.client import MoveClient
    from zvshape_ros.suite.launcher import Suite, run_parameters

    suite = Suite(run_parameters("measured", "lockstep", bag_root), namespace=namespace,
                  log_dir=log_dir)
    started = time.monotonic()
    suite.start()
    try:
        with MoveClient(f"client_{key}", namespace=namespace) as client:
            why = client.wait_ready(120.0)
            assert not why, why
            result = client.execute(distance=0.16, duration=0.76, method="proposed",
                                    settle_time=1.5, timeout=600.0)
        run = load_run(result.bag_path, require=("gyro",), namespace=namespace)
        start = [e for e in run.events if int(e["event"]) == 1][0]["header"]["stamp"]
        start_ns = int(start["sec"]) * 1_000_000_000 + int(start["nanosec"])
        sp = run.setpoints
        moving = sp["phase"] != Setpoint.PHASE_HOLD
        results[key] = dict(result=result, gyro_t=run.gyro_stamp_ns - start_ns,
                            gyro=run.gyro_rate, sp_t=sp["stamp_ns"][moving] - start_ns,
                            sp=sp["position"][moving], wall=time.monotonic() - started)
    except BaseException as err:  # noqa: BLE001 - reported by the test thread
        results[key] = err
    finally:
        suite.stop()


def _window(rec):
    keep = (rec["gyro_t"] >= -500_000_000) & (rec["gyro_t"] <= 2_260_000_000)
    return rec["gyro_t"][keep], rec["gyro"][keep]


@pytest.mark.ros
@pytest.mark.slow
def test_three_simulated_suites_at_once_give_the_idle_move_to_the_last_bit(tmp_path, ros_domain):
    """Three suites (three rigs, each the clock of its own namespace) on two cores need
    about four cores in real time: they slow down. Each move still succeeds with no
    setpoint missing, and its residual, setpoints and gyro samples are those of the same
    move on a suite that had the machine to itself."""
    results = {}
    _move_from_rest("idle", tmp_path / "bags", tmp_path / "logs_idle", results, "idle")
    if isinstance(results["idle"], BaseException):
        raise results["idle"]
    threads = [threading.Thread(target=_move_from_rest,
                                args=(ns, tmp_path / "bags", tmp_path / f"logs_{ns}", results, ns))
               for ns in ("crane_a", "crane_b", "crane_c")]
    for th in threads:
        th.start()
    for th in threads:
        th.join(900)
    idle = results["idle"]
    t_idle, g_idle = _window(idle)
    assert t_idle.size == 500 + 760 + 1500 + 1
    for ns in ("crane_a", "crane_b", "crane_c"):
        rec = results[ns]
        if isinstance(rec, BaseException):
            raise rec
        res = rec["result"]
        assert res.success, f"{ns}: {res.message}"
        assert res.setpoint_stats.missed == 0 and res.setpoint_stats.missing == 0, ns
        assert res.residual_amplitude == idle["result"].residual_amplitude, ns
        assert res.residual_peak == idle["result"].residual_peak, ns
        t, g = _window(rec)
        assert np.array_equal(t, t_idle) and np.array_equal(g, g_idle), ns
        assert np.array_equal(rec["sp_t"], idle["sp_t"]) and np.array_equal(rec["sp"], idle["sp"]), ns
    print("wall time of one suite's start and move [s]: idle "
          f"{idle['wall']:.1f}, three at once "
          + ", ".join(f"{results[ns]['wall']:.1f}" for ns in ("crane_a", "crane_b", "crane_c")))


@pytest.mark.ros
def test_a_goal_sent_while_the_rig_starts_waits_for_it(suite):
    """The player waits for the rig (rig_wait) as it waits for the shaper: a goal sent
    before the rig simulator is up is executed once the rig is there."""
    from helpers import ALL_NODES, spin_until

    suite.start(nodes=tuple(n for n in ALL_NODES if n != "rig_simulator"))
    feedback = []
    handle = suite.send(feedback, distance=0.1, duration=0.8)
    assert handle.accepted
    result = handle.get_result_async()
    assert spin_until(suite.node, lambda: feedback and "waiting for the rig" in feedback[-1].status,
                      30.0)
    time.sleep(2.0)
    suite.start(nodes=("rig_simulator",))
    assert spin_until(suite.node, result.done, 120.0), "no result"
    res = result.result().result
    assert res.success, res.message
