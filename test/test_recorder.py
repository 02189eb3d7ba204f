"""The recorder's Record service driven by a stand-in player (the test node): a bag
closed by the recorder itself while a STOP waits for the streams, a disk that hangs.

The recorder runs in its own process (the installed executable); the test node publishes
the streams it records and calls START and STOP as the player does.
"""

import os
import subprocess
from pathlib import Path

import pytest

from helpers import spin_until, tmpfs, wait_for, wait_future
from zvshape_ros import names

pytestmark = pytest.mark.ros

T0 = 1_700_000_000  # [s] the stand-in streams' first stamp


class Streams:
    """The stand-in player: setpoints and gyro messages, stamped 1 ms apart."""

    def __init__(self, node):
        from sensor_msgs.msg import Imu

        from zvshape_interfaces.msg import Setpoint
        from zvshape_interfaces.srv import Record
        from zvshape_ros.nodes import qos

        self.node, self.k = node, 0
        self.setpoint = node.create_publisher(Setpoint, names.SETPOINT_TOPIC, qos.STREAM_QOS)
        self.gyro = node.create_publisher(Imu, names.GYRO_TOPIC, qos.STREAM_QOS)
        self.record = node.create_client(Record, names.RECORD_SERVICE, qos_profile=qos.SERVICE_QOS)
        self.types = Setpoint, Imu, Record

    def ready(self):
        return (self.record.service_is_ready() and self.setpoint.get_subscription_count()
                and self.gyro.get_subscription_count())

    def stamp(self, k):
        from builtin_interfaces.msg import Time

        return Time(sec=T0 + k // 1000, nanosec=(k % 1000) * 1_000_000)

    def send(self, n, setpoints=True):
        """Publish ``n`` ticks (a gyro message each, and a setpoint unless told not to)."""
        setpoint_type, imu_type, _ = self.types
        for _ in range(n):
            if setpoints:
                sp = setpoint_type(seq=self.k)
                sp.header.stamp = self.stamp(self.k)
                self.setpoint.publish(sp)
            imu = imu_type()
            imu.header.stamp = self.stamp(self.k)
            self.gyro.publish(imu)
            self.k += 1
            spin_until(self.node, lambda: False, 0.002)

    def call(self, command, move_id, **fields):
        request = self.types[2].Request(command=command, move_id=move_id, **fields)
        return self.record.call_async(request)

    def start(self, move_id):
        return wait_future(self.node, self.call(self.types[2].Request.START, move_id, label="t"), 60.0)

    def stop_async(self, move_id, end_k=None, outcome="stopped: test"):
        fields = {"outcome": outcome}
        if end_k is not None:
            fields["end_stamp"] = self.stamp(end_k)
        return self.call(self.types[2].Request.STOP, move_id, **fields)


def _recorder(start_node, bag_root, **params):
    args = ["--ros-args", "-p", f"bag_root:={bag_root}", "-p", "match_wait:=0.5"]
    for key, value in params.items():
        args += ["-p", f"{key}:={value}"]
    return start_node("recorder", *args)


@pytest.fixture
def small_disk(tmp_path):
    with tmpfs(tmp_path / "disk", "2m") as disk:
        yield disk


@pytest.mark.timeout(300)
@pytest.mark.parametrize("closer", ["player lost", "disk full"])
def test_a_bag_closed_while_stop_waits_fails_the_stop_not_the_recorder(
        closer, tmp_path, start_node, ros_node, request):
    """A STOP waits for the streams to reach its end stamp; meanwhile the recorder closes
    the bag itself (its player went silent; the disk filled up). Seen: the STOP handler
    then used the closed bag ("'NoneType' object has no attribute 'set_custom_data'",
    "recorder is closed, cannot set custom data 'short'") and the recorder exited 1.
    Now the STOP answers with why the recording ended, and the recorder goes on."""
    disk = request.getfixturevalue("small_disk") if closer == "disk full" else tmp_path
    recorder = _recorder(start_node, disk / "bags", player_timeout=1.0, stream_wait=60.0)
    streams = Streams(ros_node)
    assert spin_until(ros_node, streams.ready, 180.0), recorder.output()
    start = streams.start(1)
    assert start.success, start.message
    streams.send(300)
    stop = streams.stop_async(1, end_k=streams.k + 100_000)   # an end the streams never reach
    streams.send(300)                                          # the STOP is waiting now
    if closer == "disk full":
        st = os.statvfs(disk)
        try:
            (disk / "filler").write_bytes(b"\0" * (st.f_bavail * st.f_frsize))
        except OSError:
            pass  # the bag took some meanwhile: full all the same
    assert spin_until(ros_node, lambda: streams.send(20, setpoints=closer != "player lost")
                      or stop.done() or not recorder.alive(), 60.0), recorder.output()
    assert recorder.alive(), recorder.output()
    answer = stop.result()
    assert not answer.success
    expected = ("the recording was closed before STOP: player lost: no " if closer == "player lost"
                else "disk full while recording to ")
    assert answer.message.startswith(expected), answer.message
    assert "Traceback" not in recorder.output(), recorder.output()
    if closer == "disk full":
        (disk / "filler").unlink()
    # the recorder serves on: the next recording opens and closes
    again = streams.start(2)
    assert again.success, (again.message, recorder.output())
    streams.send(50)
    done = wait_future(ros_node, streams.stop_async(2), 60.0)
    assert done.success, (done.message, recorder.output())
    assert Path(done.bag_path, "metadata.yaml").is_file()
