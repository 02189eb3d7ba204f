"""Every ROS name of the suite, defined once: nodes, topics, services, the action, the joint.

Nodes, the recorder, the bag loader, the analysis, the CLI and the tests import these;
nothing else spells a name. This module imports nothing, so it stands below every floor
(``zvshape_ros.bag`` reads bags by these names without importing rclpy or the nodes).

Topic, service and action names are *relative*: a node resolves them within its
namespace, so a namespace moves the whole suite. The suite's nodes are created in
:data:`DEFAULT_NAMESPACE` (``/zvshape``) unless a ``__ns`` remap (``--ros-args -r
__ns:=/crane_a``, a launch file's ``namespace``) puts them elsewhere: several suites, one
per rig, then share a graph. Bags hold the resolved names (``/crane_a/gyro``);
:func:`split` and :func:`namespaces_in` find the suite's topics in them by suffix.

Examples
--------
>>> resolve(GYRO_TOPIC)
'/zvshape/gyro'
>>> resolve(RIG_STATS_TOPIC, "crane_a")
'/crane_a/rig/move_stats'
>>> split("/plant/crane_b/carriage/joint_states")
('/plant/crane_b', 'carriage/joint_states')
>>> namespaces_in(["/crane_a/gyro", "/crane_b/gyro", "/crane_b/setpoint", "/tf"])
['/crane_a', '/crane_b']
"""

# --- node names (parameter blocks in config/zvshape.yaml use them) ---
SHAPER_NODE = "zvshape_shaper"
PLAYER_NODE = "zvshape_player"
RIG_NODE = "zvshape_rig_simulator"
EVALUATOR_NODE = "zvshape_evaluator"
RECORDER_NODE = "zvshape_recorder"
NODE_NAMES = {"shaper": SHAPER_NODE, "player": PLAYER_NODE, "rig_simulator": RIG_NODE,
              "evaluator": EVALUATOR_NODE, "recorder": RECORDER_NODE}

# --- services and the action ---
PLAN_SERVICE = "plan_move"
EXECUTE_ACTION = "execute_move"
RECORD_SERVICE = "record"

# --- commands (volatile) ---
SETPOINT_TOPIC = "setpoint"
TRAJECTORY_IN_TOPIC = "joint_trajectory"

# --- per-move notifications (volatile) and per-move state (latched, depth 1) ---
EVENT_TOPIC = "move_event"
PLAN_TOPIC = "move_plan"
REPORT_TOPIC = "report"
RIG_STATS_TOPIC = "rig/move_stats"
RECORDER_STATUS_TOPIC = "recorder/status"

# --- 1 kHz streams ---
GYRO_TOPIC = "gyro"
CARRIAGE_TOPIC = "carriage/joint_states"
TRUTH_TOPIC = "rig/pendulum_truth"
THETA_TOPIC = "theta"

# --- topics of bags recorded before MovePlan replaced them (read from bags, never published) ---
LEGACY_REQUEST_TOPIC = "request"
LEGACY_TRAJECTORY_TOPIC = "planned_trajectory"

JOINT = "carriage"

# --- the two-mode crane: relative names, resolved in the nodes' namespace ---
PAYLOAD_GYRO_TOPIC = "payload/gyro"      # sensor_msgs/Imu of the payload's gyro (1 kHz)
MODAL_REPORT_TOPIC = "modal_report"      # ModalReport per move, latched (depth 1)

# --- trajectory controllers and the live view (relative names) ---
#: where a ros2_control JointTrajectoryController named carriage_controller listens
CONTROLLER_TRAJECTORY_TOPIC = "carriage_controller/joint_trajectory"
#: where a joint_state_broadcaster publishes (every joint of the controller manager)
JOINT_STATES_TOPIC = "joint_states"
VIEWER_NODE = "zvshape_viewer"

# --- the player's setpoint loop in a process of its own (nodes/player/stream_proc.py) ---
PLAYER_STREAM_NODE = "player_stream"

# --- shape any trajectory (relative names: resolved in the node's namespace) ---
SHAPE_SERVICE = "shape_trajectory"
SHAPE_IN_TOPIC = "shaper/trajectory_in"
SHAPE_OUT_TOPIC = "shaper/trajectory_shaped"

# --- simulated time ---
#: The name rclpy's TimeSource subscribes to (absolute, as in every ROS graph).
CLOCK_TOPIC = "/clock"
#: Where a suite's lockstep rig keeps its clock: each suite in the graph is a simulation
#: of its own, so the harnesses remap ``/clock`` into the suite's namespace for every
#: node of it (:data:`CLOCK_REMAP`; ``/zvshape/clock`` by default).
SUITE_CLOCK_TOPIC = "clock"
#: The ``--ros-args -r`` rule that does it.
CLOCK_REMAP = f"{CLOCK_TOPIC}:={SUITE_CLOCK_TOPIC}"

# --- namespaces ---
#: Where the suite's nodes are unless a ``__ns`` remap moves them (bags recorded before
#: names were relative hold ``/zvshape/...`` too).
DEFAULT_NAMESPACE = "/zvshape"
#: Every topic a recorder of the suite writes or a bag of it may hold, legacy ones included.
BAG_TOPICS = (SETPOINT_TOPIC, CARRIAGE_TOPIC, GYRO_TOPIC, THETA_TOPIC, TRUTH_TOPIC, PLAN_TOPIC,
              EVENT_TOPIC, REPORT_TOPIC, RIG_STATS_TOPIC, RECORDER_STATUS_TOPIC,
              TRAJECTORY_IN_TOPIC, LEGACY_REQUEST_TOPIC, LEGACY_TRAJECTORY_TOPIC,
              PAYLOAD_GYRO_TOPIC, MODAL_REPORT_TOPIC, CONTROLLER_TRAJECTORY_TOPIC,
              JOINT_STATES_TOPIC)


def namespace(ns=None):
    """``ns`` as an absolute namespace: ``"crane_a"`` -> ``"/crane_a"``, ``""``/``"/"`` ->
    ``"/"``, None -> :data:`DEFAULT_NAMESPACE`.

    Raises
    ------
    ValueError
        A name that is not a valid ROS namespace (tokens of letters, digits and ``_``,
        not starting with a digit, separated by single ``/``).
    """
    if ns is None:
        return DEFAULT_NAMESPACE
    text = str(ns).strip()
    tokens = text.strip("/").split("/") if text.strip("/") else []
    for token in tokens:
        if not token or not (token[0].isalpha() or token[0] == "_") \
                or not all(c.isalnum() or c == "_" for c in token) or not token.isascii():
            raise ValueError(f"namespace = {ns!r}: must be tokens of letters, digits and '_' "
                             "(not starting with a digit) separated by '/', e.g. 'crane_a'")
    return "/" + "/".join(tokens)


def resolve(name, ns=None):
    """The absolute name of the suite's relative ``name`` in namespace ``ns`` (default
    :data:`DEFAULT_NAMESPACE`); an absolute ``name`` is returned as it is."""
    if name.startswith("/"):
        return name
    ns = namespace(ns)
    return ("" if ns == "/" else ns) + "/" + name


def split(topic, names=BAG_TOPICS):
    """``(namespace, relative name)`` of an absolute ``topic`` that ends in one of the
    suite's ``names`` (the longest that fits), or None."""
    best = None
    for name in names:
        if topic.endswith("/" + name) and (best is None or len(name) > len(best)):
            best = name
    if best is None:
        return None
    return topic[:-len(best) - 1] or "/", best


def namespaces_in(topics, names=BAG_TOPICS):
    """The namespaces (sorted) under which ``topics`` hold at least one of ``names``."""
    found = set()
    for topic in topics:
        hit = split(topic, names)
        if hit is not None:
            found.add(hit[0])
    return sorted(found)


def parameter_key(node_name):
    """The key of ``node_name``'s block in a parameters file, matching it in any namespace
    (rcl matches a plain ``zvshape_shaper`` only in the root namespace).

    >>> parameter_key(SHAPER_NODE)
    '/**/zvshape_shaper'
    """
    return "/**/" + node_name
