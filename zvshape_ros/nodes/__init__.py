"""The ROS nodes, one subpackage each (``player/``, ``shaper/``, ``rig/``, ``evaluator/``,
``viewer/``; the recorder is one module), on the shared rclpy glue at this level: ``common``,
``qos``, ``parameters`` (the parameter table), ``realtime``, ``suite_time``, ``trajmsg`` and
``start`` (the executables' entry points)."""
