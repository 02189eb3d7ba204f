"""The rig simulator node (:mod:`~zvshape_ros.nodes.rig.node`, executable
``rig_simulator``): the ROS side of :mod:`zvshape_ros.rig`, with its realtime link
(:mod:`~zvshape_ros.nodes.rig.link`) and the trajectory-controller input
(:mod:`~zvshape_ros.nodes.rig.trajectory`)."""
