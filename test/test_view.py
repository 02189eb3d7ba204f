"""Issue 11 §3: the live view (Foxglove WebSocket) seen by a WebSocket client that speaks
the protocol as the Foxglove app does (:mod:`zvshape_ros.nodes.viewer.foxglove_client`)."""

import re

import pytest

from helpers import ALL_NODES, wait_for
from zvshape_ros.nodes.viewer.foxglove_client import ViewClient


@pytest.mark.ros
def test_live_view_streams_theta_at_its_rate_and_the_move_report(suite):
    suite.start("ideal", nodes=tuple(n for n in ALL_NODES if n != "recorder"))
    viewer = suite._start_node("viewer", "--ros-args", "-p", "port:=0", "-p", "view_rate:=40.0")
    assert wait_for(lambda: "live view on ws://" in viewer.output(), 30), viewer.output()
    port = int(re.search(r"live view on ws://127\.0\.0\.1:(\d+)", viewer.output()).group(1))
    client = ViewClient(port)
    try:
        assert client.ws.subprotocol == "foxglove.sdk.v1"
        topics = ("/theta", "/carriage", "/setpoint", "/plan", "/move_event", "/report")
        assert wait_for(lambda: all(t in client.channels for t in topics), 20), client.channels
        assert client.channels["/theta"]["metadata"]["rate_hz"] == "40"
        client.subscribe("/theta", "/setpoint", "/plan", "/move_event", "/report")
        _, result, _ = suite.execute(method="proposed", distance=0.16, duration=0.76,
                                     skip_recording=True)
        assert result.success, result.message
        assert wait_for(lambda: any(r["move_id"] == result.move_id
                                    for _, r in client.data.get("/report", [])), 20), client.data.keys()
    finally:
        client.close()
    report = [r for _, r in client.data["/report"] if r["move_id"] == result.move_id][-1]
    assert report["residual_amplitude_deg"] == pytest.approx(
        result.residual_amplitude * 57.29577951308232, rel=1e-9)
    plan = [p for _, p in client.data["/plan"] if p["move_id"] == result.move_id][-1]
    assert 100 < len(plan["t"]) <= 501 and plan["position"][-1] == pytest.approx(0.16, abs=1e-9)
    events = [e["event"] for _, e in client.data["/move_event"] if e["move_id"] == result.move_id]
    assert events == ["started", "finished"], events
    # theta during the move: the newest sample at each 25 ms tick of the viewer, so about
    # 40 a second between the arrival of the move's start event and of its report (the
    # stamps are the lockstep rig's, which lag the wall clock on a loaded machine: the
    # count is taken on arrival); generous bounds, a count, not a timing
    stamps = [ns for ns, _ in client.data["/theta"]]
    assert stamps == sorted(stamps)
    t0 = client.arrived["/move_event"][0]
    t1 = [t for t, (_, r) in zip(client.arrived["/report"], client.data["/report"])
          if r["move_id"] == result.move_id][0]
    n = sum(t0 <= t <= t1 for t in client.arrived["/theta"])
    assert 0.2 * 40 * (t1 - t0) <= n <= 1.5 * 40 * (t1 - t0) + 5, (n, t1 - t0)
    angles = [d["angle"] for _, d in client.data["/theta"]]
    assert all(a is None or isinstance(a, float) for a in angles)     # NaN goes as null
    assert max(abs(a) for a in angles if a is not None) > 0.1         # the 13 deg swing
    moving = [d["position"] for _, d in client.data["/setpoint"]]
    assert min(moving) < 0.01 and max(moving) > 0.15          # the setpoint went 0 -> 0.16


@pytest.mark.ros
def test_zvshape_launch_view_starts_the_viewer_and_it_prints_its_port(ros_domain):
    # `zvshape launch --view` adds the viewer to the suite (here beside the evaluator
    # only); it says where it listens, on 127.0.0.1 only, and a client gets its channels
    import os
    import signal
    import subprocess
    import sys

    from zvshape_ros import rosenv

    launch = subprocess.Popen([sys.executable, "-m", "zvshape_ros.cli", "launch", "--nodes",
                               "evaluator", "--view", "--view-port", "0", "--no-respawn",
                               "--domain", str(ros_domain)], env=rosenv.child_env(),
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                              start_new_session=True)
    lines = []
    try:
        for text in launch.stdout:
            lines.append(text)
            found = re.search(r"live view on ws://(127\.0\.0\.1):(\d+)", text)
            if found:
                break
        assert found, "".join(lines)
        client = ViewClient(int(found.group(2)))
        try:
            assert wait_for(lambda: "/theta" in client.channels, 20), client.channels
        finally:
            client.close()
    finally:
        os.killpg(launch.pid, signal.SIGINT)
        out, _ = launch.communicate(timeout=30)
    assert "started evaluator, viewer" in "".join(lines), "".join(lines)
    assert launch.returncode == 0, "".join(lines) + out
