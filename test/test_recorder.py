"""The recorder's Record service driven by a stand-in player (the test node): a bag
closed by the recorder itself while a STOP waits for the streams, a disk that hangs.

The recorder runs in its own process (the installed executable); the test node publishes
the streams it records and calls START and STOP as the player does.
"""

import contextlib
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


@contextlib.contextmanager
def freezable_disk(folder, size="32M"):
    """A real ext4 filesystem (a loop-mounted image) on ``folder`` that ``fsfreeze`` can
    hang: every write(2) to it blocks, uninterruptibly, until it is thawed -- a disk that
    hangs, for real. Thawed before it is unmounted, whatever happened (a process blocked
    on it cannot even be killed before). The tests run as root here; if the mount is
    refused the test fails with the reason."""
    folder.mkdir(parents=True, exist_ok=True)
    image = folder.with_name(folder.name + ".img")
    subprocess.run(["truncate", "-s", size, str(image)], check=True)
    subprocess.run(["mkfs.ext4", "-q", "-F", str(image)], check=True, capture_output=True)
    done = subprocess.run(["mount", "-o", "loop", str(image), str(folder)],
                          capture_output=True, text=True)
    if done.returncode:
        pytest.fail(f"the hanging-disk test needs a loop-mounted ext4 and `mount -o loop` "
                    f"failed (run the tests as root, with loop devices): {done.stderr.strip()}")
    try:
        yield folder
    finally:
        subprocess.run(["fsfreeze", "--unfreeze", str(folder)], capture_output=True)
        if subprocess.run(["umount", str(folder)]).returncode:
            subprocess.run(["umount", "-l", str(folder)])
        image.unlink(missing_ok=True)


def _freeze(folder, frozen):
    subprocess.run(["fsfreeze", "--freeze" if frozen else "--unfreeze", str(folder)], check=True)


@pytest.mark.timeout(300)
def test_a_writer_stuck_on_a_hanging_disk_fails_the_recording_not_the_recorder(
        tmp_path, start_node, ros_node):
    """Today a writer stuck for good (a disk that hangs) was not seen: the heartbeat
    comes from a thread of its own and went on saying "recording", and a STOP waited
    on the bag for ever. Here the bag's filesystem is frozen mid-recording: the status
    names the stuck writer within WRITE_STUCK, STOP answers at once with it, a START is
    refused; once the disk is back the failed bag is closed and the next one records."""
    from zvshape_interfaces.msg import RecorderStatus
    from zvshape_ros.bag.reader import open_bag
    from zvshape_ros.nodes import qos

    statuses = []
    ros_node.create_subscription(RecorderStatus, names.RECORDER_STATUS_TOPIC, statuses.append,
                                 qos.HEARTBEAT_QOS)
    with freezable_disk(tmp_path / "disk") as disk:
        recorder = _recorder(start_node, disk / "bags", player_timeout=60.0)
        streams = Streams(ros_node)
        assert spin_until(ros_node, streams.ready, 180.0), recorder.output()
        start = streams.start(1)
        assert start.success, start.message
        streams.send(300)
        try:
            _freeze(disk, True)
            assert spin_until(ros_node, lambda: streams.send(20) or any(
                "stuck" in s.error for s in statuses), 60.0), recorder.output()
            st = next(s for s in statuses if s.error)
            assert st.move_id == 1 and st.error.startswith(
                f"the bag writer is stuck: a write to {start.bag_path} has not returned for "), st
            stop = wait_future(ros_node, streams.stop_async(1, end_k=streams.k), 60.0)
            assert not stop.success and stop.message == st.error, stop.message
            refused = streams.start(2)
            assert not refused.success and refused.message == f"cannot record: {st.error}"
            assert recorder.alive(), recorder.output()
        finally:
            _freeze(disk, False)
        # the write returns: the failed bag is closed, with the error in its metadata
        assert wait_for(lambda: f"closed {start.bag_path}" in recorder.output(), 60.0), \
            recorder.output()
        assert open_bag(start.bag_path).custom_data["error"] == st.error
        again = streams.start(3)
        assert again.success, (again.message, recorder.output())
        streams.send(50)
        done = wait_future(ros_node, streams.stop_async(3), 60.0)
        assert done.success, (done.message, recorder.output())
        assert recorder.stop() == 0 and "Traceback" not in recorder.output(), recorder.output()


@pytest.mark.timeout(300)
def test_a_move_whose_disk_hangs_is_aborted_naming_the_stuck_writer(suite, tmp_path):
    """The whole suite: the bags' disk hangs 0.5 s into a 3 s move. The move completes
    and is aborted with the stuck writer (the recorder's status, then STOP's answer), as
    with a full disk; once the disk is back the failed bag is closed. (The next
    recording after a hang is the stand-in test's: here the writer's queue still holds
    the seconds the hang lasted, which a loaded machine takes a while to work off.)"""
    from action_msgs.msg import GoalStatus

    with freezable_disk(tmp_path / "disk") as disk:
        suite.bag_root = disk / "bags"
        suite.start("ideal")
        feedback = []
        handle = suite.send(feedback, distance=0.2, duration=3.0, settle_time=1.0)
        assert handle.accepted
        result = handle.get_result_async()
        try:
            assert spin_until(suite.node, lambda: feedback and feedback[-1].elapsed >= 0.5, 30.0)
            _freeze(disk, True)
            response = wait_future(suite.node, result, 60.0)
        finally:
            _freeze(disk, False)
        message = response.result.message
        assert response.status == GoalStatus.STATUS_ABORTED, message
        assert "recording failed at t = " in message and \
            "the bag writer is stuck: a write to " in message, message
        recorder = suite.procs["recorder"]
        assert wait_for(lambda: f"closed {response.result.bag_path}" in recorder.output(), 60.0), \
            recorder.output()
        assert Path(response.result.bag_path, "metadata.yaml").is_file()
        assert recorder.alive() and "Traceback" not in recorder.output(), recorder.output()
