"""The setpoint loop in a process of its own (issue 12): what the player relies on."""

import os
import signal

import numpy as np
import pytest

from helpers import spin_until


@pytest.mark.ros
def test_stream_process_streams_splices_and_reports_like_the_thread(ros_node):
    from zvshape_interfaces.msg import Setpoint
    from zvshape_ros.nodes import qos
    from zvshape_ros.nodes.player.stream import MoveProgram, program_stats
    from zvshape_ros.nodes.player.stream_proc import StreamProcess

    got = []
    ros_node.create_subscription(Setpoint, "/test/setpoint", got.append, qos.STREAM_IN_QOS)
    stream = StreamProcess("/test/setpoint", "test_stream", "/", 1000.0)
    stream.start()
    try:
        assert stream.hold_position is None and not stream.busy
        assert stream.set_hold(0.25) and stream.hold_position == 0.25
        assert spin_until(ros_node, lambda: stream.subscription_count() >= 1 and got, 30.0)
        assert got[-1].phase == Setpoint.PHASE_HOLD and got[-1].position == 0.25
        # Ctrl-C to the player's process group must not stop the stream: its own group
        assert os.getpgid(stream.proc.pid) != os.getpgid(0)
        stream.proc.send_signal(signal.SIGINT)
        n = 3000
        position = 0.25 + np.linspace(0.0, 0.1, n)
        prog = stream.play(MoveProgram.with_preroll(77, 0.25, 50, position, np.zeros(n),
                                                    np.zeros(n)))
        assert stream.busy and not stream.set_hold(0.0)   # no hold while a move streams
        with pytest.raises(RuntimeError, match="still streaming"):
            stream.play(MoveProgram(78, position, np.zeros(n), np.zeros(n)))
        assert spin_until(ros_node, lambda: prog.started and prog.index > 500, 30.0)
        at = prog.index + 200
        ramp = (np.full(10, position[at]), np.zeros(10), np.zeros(10))
        assert stream.replace(prog, at, ramp)
        assert not stream.replace(prog, 10, ramp)           # already past sample 10
        assert prog.done.wait(30.0)
        assert prog.stop_index == at and prog.length == at + 10
        stats = program_stats(prog, stream.period_ns)
        assert stats.planned == n and stats.sent == at - 50 + 10 and stats.missed == 0
        assert stream.hold_position == pytest.approx(position[at])
        assert not stream.busy
        assert spin_until(ros_node, lambda: any(m.move_id == 77 and m.last for m in got), 30.0)
        move = [m for m in got if m.move_id == 77]
        assert np.all(np.diff([m.seq for m in move]) == 1)
        assert [m.position for m in move if m.phase == Setpoint.PHASE_MOVE] == \
            pytest.approx(list(position[:at - 50]))
        assert move[-1].phase == Setpoint.PHASE_STOP and prog.start_seq == \
            next(m.seq for m in move if m.phase == Setpoint.PHASE_MOVE)
    finally:
        stream.close()
    assert stream.proc.returncode == 0
