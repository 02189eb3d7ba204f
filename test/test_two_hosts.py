"""The suite on two hosts: network namespaces joined by a veth pair (:mod:`netns`).

Both splits a user would choose (:data:`twohost.SPLITS`), each on the lockstep and the
realtime rig clock, against the same move on one host; a rig whose clock is 0.2 s off the
player's; the link cut for 1 s in the middle of an 8 s move; a link too slow for the 1 kHz
streams. Every node is a real process inside its host, found by the others through the ROS
environment only (domain id, ``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET``,
``ROS_STATIC_PEERS``). DDS packets are counted on the veth and on eth0 (none there).

If network namespaces cannot be made here, every test fails with the reason (no skip).
"""

import math

import numpy as np
import pytest

from netns import NetnsError, TwoHosts
from twohost import Deployment
from zvshape_ros import rosenv
from zvshape_ros.bag.run import find_gaps, load_run

pytestmark = [pytest.mark.ros, pytest.mark.timeout(300)]

MOVE = {"distance": 0.16, "duration": 0.76, "method": "proposed", "unshaped": "versine"}
#: the long move of the link tests: the link goes down at its middle for LINK_DOWN seconds
LONG_MOVE = {"distance": 0.4, "duration": 8.0, "method": "proposed", "unshaped": "versine"}
LINK_DOWN = 1.0
STATUS_SUCCEEDED, STATUS_ABORTED = 4, 6


@pytest.fixture
def hosts(tmp_path):
    try:
        two = TwoHosts().up()
    except NetnsError as err:
        pytest.fail(f"the two-host tests need network namespaces and a veth pair: {err}")
    yield two
    two.down()


@pytest.fixture
def domain():
    d = rosenv.claim_domain({})
    yield d
    rosenv.release_domain(d)


def run_moves(hosts, split, domain, tmp, moves, clock="lockstep", rig="measured",
              overrides=None, env_extra=None, marks=(), on_mark=None):
    """Start ``split``, run ``moves`` from a client on the station; (results, deployment,
    packets on the veth, packets on eth0). The deployment is stopped on return."""
    dep = Deployment(hosts, split, domain, tmp / split, rig=rig, clock=clock,
                     overrides=overrides, env_extra=env_extra)
    (tmp / split).mkdir(parents=True, exist_ok=True)
    counters = dep.counters()
    try:
        dep.start()
        client = dep.client(moves, marks=marks)
        ready = client.wait_for("ready", 90.0)
        assert ready and ready.get("ready"), (ready, dep.dump())
        if on_mark is not None:
            mark = client.wait_for("progress", 120.0)
            assert mark, dep.dump()
            on_mark(dep)
        results = client.results(len(moves), 150.0)
        assert len(results) == len(moves), (results, dep.dump())
        crashed = dep.crashed()
        assert not crashed, (crashed, dep.dump())
        veth, eth0 = counters["veth"].count(), counters["eth0"].count()
    except BaseException:
        print(dep.dump())
        raise
    finally:
        codes = dep.stop()
        for c in counters.values():
            c.close()
    assert all(code == 0 for code in codes.values()), (codes, dep.dump())
    return results, dep, veth, eth0


def on_stream_time_line(name, stamps):
    """A stream of the rig's: its stamps only go forward, from the bag's first sample.

    A realtime rig stamps what it publishes before its first setpoint on its own clock,
    then on the setpoints' time line: a jump back as large as the clocks' offset. The
    player starts a recording only once the rig's state is on that time line
    (the move's ``follow`` state), so no bag holds the jump."""
    s = np.asarray(stamps)
    back = np.flatnonzero(np.diff(s) < 0)
    assert back.size == 0, (f"{name}: the stamps go back {back.size} times, first by "
                            f"{(s[back[0]] - s[back[0] + 1]) * 1e-6:.1f} ms at "
                            f"{(s[back[0]] - s[0]) * 1e-9:.3f} s")
    return s


def check_complete(result):
    """0 setpoints missing at the rig and 0 samples missing in the bag."""
    st = result["stats"]
    assert result["success"], result
    assert st["missing"] == 0 and st["received"] == st["planned"] == st["sent"], st
    run = load_run(result["bag_path"])
    assert run.has_metadata and run.custom_data.get("outcome") == "finished", run.custom_data
    for name, stamps in (("gyro", run.gyro_stamp_ns), ("carriage", run.carriage_stamp_ns),
                         ("theta", run.angle["stamp_ns"]), ("setpoint", run.setpoints["stamp_ns"])):
        stamps = on_stream_time_line(name, stamps)
        assert len(stamps) > 2000, (name, len(stamps))
        assert find_gaps(np.asarray(stamps) * 1e-9, 1e-3).size == 0, f"{name}: samples missing"
        assert np.all(np.diff(stamps) == 1_000_000), f"{name}: not every period present"
    return run


@pytest.mark.parametrize("clock", ["lockstep", "realtime"])
def test_both_splits_run_the_move_as_one_host_does(hosts, domain, tmp_path, clock):
    residual, packets = {}, {}
    for split in ("single-host", "stream-across", "stream-local"):
        (result,), dep, veth, eth0 = run_moves(hosts, split, domain, tmp_path, [MOVE], clock)
        check_complete(result)
        residual[split] = result["residual_amplitude"]
        packets[split] = (veth, eth0)
        assert eth0 == 0, f"{split}: {eth0} DDS packets on eth0"
        print(f"{clock} {split}: residual {result['residual_amplitude']!r} rad, stats "
              f"{result['stats']}, DDS packets on the veth {veth}, on eth0 {eth0}")
    # on one host only discovery crosses the veth (its static peer is the empty rig
    # host); both splits cross it with every sample of the streams that cross, each a
    # datagram of its own: shared memory did not carry them
    samples = 1000 * (0.6 + MOVE["duration"] + 1.5)
    assert packets["stream-across"][0] > 2 * samples and packets["stream-local"][0] > 2 * samples, \
        packets
    assert packets["single-host"][0] < 0.1 * min(packets["stream-across"][0],
                                                 packets["stream-local"][0]), packets
    ref = residual["single-host"]
    assert 0.001 < ref < 0.1, residual           # the measured rig does swing a little
    for split in ("stream-across", "stream-local"):
        # setpoints applied one per tick by sequence number, outputs stamped on the
        # setpoints' time line: the same physics, the same gyro record, on either clock
        assert residual[split] == pytest.approx(ref, rel=1e-12, abs=1e-15), residual


@pytest.mark.parametrize("offset", [0.2, -0.2])
def test_rig_clock_offset_from_the_player_changes_nothing(hosts, domain, tmp_path, offset):
    # the realtime rig on a host whose clock is `offset` s off the player's (test hook
    # ZVSHAPE_TEST_CLOCK_OFFSET): it holds by sequence number and stamps on the player's
    # time line, so the move is the lockstep one to the last bit
    env = {"rig_simulator": {"ZVSHAPE_TEST_CLOCK_OFFSET": str(offset)}}
    (ref,), *_ = run_moves(hosts, "single-host", domain, tmp_path / "ref", [MOVE], "lockstep")
    (result,), dep, *_ = run_moves(hosts, "stream-across", domain, tmp_path / "off", [MOVE],
                                   "realtime", env_extra=env)
    run = check_complete(result)
    assert result["residual_amplitude"] == pytest.approx(ref["residual_amplitude"], rel=1e-12)
    # the gyro is on the setpoints' time line, not 0.2 s off it
    start = next(e for e in run.events if e["event"] == 1)
    start_ns = start["header"]["stamp"]["sec"] * 1_000_000_000 + start["header"]["stamp"]["nanosec"]
    assert np.any(run.gyro_stamp_ns == start_ns + 1_000_000), "gyro not on the setpoint grid"


def swing(t, angle):
    """Swing amplitude [rad] of a recorded angle: half its peak to peak about a straight line
    (the integrated gyro drifts slowly: bias error and noise since the move started)."""
    line = np.polyval(np.polyfit(t, angle, 1), t)
    return 0.5 * float(np.ptp(angle - line))


def angle_window(run, t0_ns, lo, hi):
    """The evaluator's angle [rad] recorded in ``[t0 + lo, t0 + hi]`` [s]."""
    t = (np.asarray(run.angle["stamp_ns"]) - t0_ns) * 1e-9
    a = np.asarray(run.angle["angle"])
    sel = (t >= lo) & (t <= hi) & np.isfinite(a)
    return t[sel], a[sel]


@pytest.mark.parametrize("split", ["stream-across", "stream-local"])
def test_link_down_for_a_second_mid_move(hosts, domain, tmp_path, split):
    import time

    cut = {}

    def pull_the_cable(dep):
        cut["at"] = time.time()
        hosts.link(False)
        time.sleep(LINK_DOWN)
        hosts.link(True)

    back = dict(MOVE, distance=0.1)
    results, dep, veth, eth0 = run_moves(
        hosts, split, domain, tmp_path, [LONG_MOVE, back], "realtime",
        overrides={"player": {"recorder_timeout": 0.6 if split == "stream-local" else 1.0}},
        marks=(0.5,), on_mark=pull_the_cable)
    first, second = results
    print(f"{split}: first move: {first['message']!r}\nsecond: success {second['success']}, "
          f"residual {second['residual_amplitude']!r}, stats {second['stats']}")
    assert eth0 == 0
    run = load_run(first["bag_path"])                 # closed (metadata.yaml) and readable
    outcome = run.custom_data.get("outcome", "")
    assert run.has_metadata, run.warnings
    start = next(e for e in run.events if e["event"] == 1)
    t0 = start["header"]["stamp"]["sec"] * 1_000_000_000 + start["header"]["stamp"]["nanosec"]
    lost_at = cut["at"] - t0 * 1e-9
    if split == "stream-across":
        # the stream stopped at the rig: its watchdog stopped the carriage, the player
        # lost the rig's state; the result and the bag say both in words
        assert first["status"] == STATUS_ABORTED
        assert "link to the rig lost at t = " in first["message"], first
        # either the rig's watchdog stopped the carriage, or -- when the rig had more than
        # the outage queued (its latency budget grows with a starved process) -- the
        # player's own stop ramp reached it once the link was back; either way it says so
        itself = "the rig reports: link to the player lost at t = " in first["message"]
        assert itself or "the rig reports the move ran to its end" in first["message"], first
        if itself:
            assert "brought the carriage to rest itself" in first["message"], first
        assert "link to the rig lost at t = " in outcome, outcome
        said = float(first["message"].split("link to the rig lost at t = ")[1].split(" s")[0])
        assert abs(said - lost_at) < 0.3, (said, lost_at)
        # the swing: the rig's ZV-shaped stop cancels what it excites itself, so after it
        # the pendulum swings no more than the move made it swing before the cut, plus
        # 0.5 deg (a dead stop at the move's speed there, 0.08 m/s, leaves about 4 deg)
        tb, before = angle_window(run, t0, lost_at - 1.5, lost_at)
        # the rig trips 0.5 s after the cut (latency budget + link_timeout), stops in 0.55 s
        ta, after = angle_window(run, t0, lost_at + 1.1, lost_at + 3.0)
        assert before.size > 1000 and after.size > 700, (before.size, after.size, outcome)
        bound = swing(tb, before) + math.radians(0.5)
        print(f"swing before the cut {math.degrees(swing(tb, before)):.3f} deg, after the "
              f"rig's stop {math.degrees(swing(ta, after)):.3f} deg (bound "
              f"{math.degrees(bound):.3f} deg), {after.size} samples")
        assert swing(ta, after) <= bound
    else:
        # the stream stayed on the rig: the move ran to its end; the player lost the
        # station's recorder for the second and says so
        assert "link to the recorder lost at t = " in first["message"], first
        assert first["stats"]["missing"] == 0 and first["stats"]["received"] == \
            first["stats"]["planned"], first
        assert math.isfinite(first["residual_amplitude"]), first
        assert "link to the recorder lost at t = " in outcome, outcome
        said = float(first["message"].split("link to the recorder lost at t = ")[1].split(" s")[0])
        assert abs(said - lost_at) < 0.8, (said, lost_at)
    gaps = find_gaps(np.asarray(run.gyro_stamp_ns) * 1e-9, 1e-3)
    print(f"{split}: bag outcome {outcome!r}; gyro gaps in the bag: {gaps.size}")
    # the link is back: the next move runs cleanly
    assert second["success"], second
    check_complete(second)


def test_link_too_slow_for_the_streams_is_reported(hosts, domain, tmp_path):
    # 200 kbit/s each way: the 1 kHz streams need several Mbit/s
    def throttle(dep):
        hosts.limit("200kbit", burst="4kb", latency="100ms")

    results, dep, *_ = run_moves(hosts, "stream-across", domain, tmp_path, [MOVE], "realtime",
                                 marks=(0.02,), on_mark=throttle)   # once the move streams
    hosts.unlimit()
    (result,) = results
    print(f"slow link: {result['message']!r}, stats {result['stats']}")
    assert not result["success"], result
    st = result["stats"]
    assert "the rig missed" in result["message"] or "rig lost" in result["message"] \
        or "incomplete" in result["message"], result
    # the numbers say it too: setpoints missing at the rig, or the report (or a part of
    # the graph) lost on the way
    assert st["missing"] > 0 or "lost" in result["message"] or \
        "no /zvshape/report" in result["message"], (st, result["message"])
