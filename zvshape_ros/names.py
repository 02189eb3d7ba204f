"""Every ROS name of the suite, defined once: nodes, topics, services, the action, the joint.

Nodes, the recorder, the bag loader, the analysis, the CLI and the tests import these;
nothing else spells a name. This module imports nothing, so it stands below every floor
(``zvshape_ros.bag`` reads bags by these names without importing rclpy or the nodes).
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
PLAN_SERVICE = "/zvshape/plan_move"
EXECUTE_ACTION = "/zvshape/execute_move"
RECORD_SERVICE = "/zvshape/record"

# --- commands (volatile) ---
SETPOINT_TOPIC = "/zvshape/setpoint"
TRAJECTORY_IN_TOPIC = "/zvshape/joint_trajectory"

# --- per-move notifications (volatile) and per-move state (latched, depth 1) ---
EVENT_TOPIC = "/zvshape/move_event"
PLAN_TOPIC = "/zvshape/move_plan"
REPORT_TOPIC = "/zvshape/report"
RIG_STATS_TOPIC = "/zvshape/rig/move_stats"
RECORDER_STATUS_TOPIC = "/zvshape/recorder/status"

# --- 1 kHz streams ---
GYRO_TOPIC = "/zvshape/gyro"
CARRIAGE_TOPIC = "/zvshape/carriage/joint_states"
TRUTH_TOPIC = "/zvshape/rig/pendulum_truth"
THETA_TOPIC = "/zvshape/theta"

# --- topics of bags recorded before MovePlan replaced them (read from bags, never published) ---
LEGACY_REQUEST_TOPIC = "/zvshape/request"
LEGACY_TRAJECTORY_TOPIC = "/zvshape/planned_trajectory"

JOINT = "carriage"

# --- issue 11 §1: shape any trajectory (relative names: resolved in the node's namespace) ---
SHAPE_SERVICE = "shape_trajectory"
SHAPE_IN_TOPIC = "shaper/trajectory_in"
SHAPE_OUT_TOPIC = "shaper/trajectory_shaped"

# --- issue 11 §4: simulated time (the ROS-wide name rclpy's TimeSource subscribes to: absolute) ---
CLOCK_TOPIC = "/clock"
