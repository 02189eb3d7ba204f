"""The live view (:mod:`~zvshape_ros.nodes.viewer.node`, a Foxglove WebSocket server) and the
minimal Foxglove client the tests and benchmarks watch it with
(:mod:`~zvshape_ros.nodes.viewer.foxglove_client`, no ROS)."""
