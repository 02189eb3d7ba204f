"""The suite's QoS profiles, named as in ros2/demos ``talker_qos.py``.

What is latched is what a late joiner needs (the newest plan, the newest report);
commands and notifications are volatile, so a node that starts (or restarts) later never
acts on an old move's messages.
"""

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

#: 1 kHz streams, publisher side: reliable; the history covers retransmission only: 10 s,
#: as the reader side, so a reader on another host starved of CPU (or behind a link that
#: stalled) for seconds is repaired, not given a gap (2 s lost samples on a loaded machine).
STREAM_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10000,
                        reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.VOLATILE)
#: 1 kHz streams, subscriber side: the reader history is what absorbs a stalled Python
#: process (Fast DDS receives and acknowledges in its own threads): 10 s at 1 kHz.
STREAM_IN_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10000,
                           reliability=ReliabilityPolicy.RELIABLE,
                           durability=DurabilityPolicy.VOLATILE)
#: Polled state (the player's view of the rig, the angle, the recorder): the newest only.
LATEST_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                        reliability=ReliabilityPolicy.BEST_EFFORT,
                        durability=DurabilityPolicy.VOLATILE)
#: Per-move state a late joiner needs (the newest plan, the newest report): latched, depth 1.
STATE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                       reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: Per-move notifications (move events, the rig's move statistics): reliable, volatile.
EVENT_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                       reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE)
#: Commands (a ready trajectory to stream): volatile, as ros2_control's trajectory
#: controller subscribes, so a restarted player never executes a stale one.
COMMAND_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)
#: Simulated time on /clock, publisher side: the newest only, offered reliable, so both a
#: best-effort subscriber (rclpy's TimeSource, rclcpp's ``ClockQoS``) and a reliable one
#: (a tool's default profile) match it.
CLOCK_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                       reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE)
#: Heartbeats (the recorder's status): best effort, newest only.
HEARTBEAT_QOS = LATEST_QOS
#: Every service and action the suite serves or calls, on both sides. Server side: a
#: request queue for the clients a rig has (the default depth 10 drops the 11th concurrent
#: request without a word). Client side: DDS delivers every response of a service to every
#: client of it (each takes its own), so a client's response queue must hold the answers
#: to all clients calling at once, or its own is overwritten before it is taken.
SERVICE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)


def action_client_profiles():
    """``ActionClient`` keyword arguments: :data:`SERVICE_QOS` for its goal, result and
    cancel services (see :data:`SERVICE_QOS` for why a client needs it too)."""
    return {"goal_service_qos_profile": SERVICE_QOS, "result_service_qos_profile": SERVICE_QOS,
            "cancel_service_qos_profile": SERVICE_QOS}
