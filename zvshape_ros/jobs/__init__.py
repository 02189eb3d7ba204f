"""The shaper's design jobs, ROS-free: what a worker process of the shaper's pool runs
(numpy, scipy and :mod:`zvshape_ros.shaping` only; no rclpy, no node module)."""
