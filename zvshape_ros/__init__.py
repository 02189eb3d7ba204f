"""zvshape_ros: time-domain zero-vibration command generation for carriage-pendulum rigs.

Floors, bottom up (nothing imports a floor above its own):

- ``zvshape_ros.errors``: the one error type, :class:`~zvshape_ros.errors.InputError`, that
  every floor raises for input it refuses (imports nothing).
- ``zvshape_ros.names``: every ROS name of the suite (imports nothing).
- ``zvshape_ros.shaping``: the paper's method and the shapers it is compared with (numpy/scipy).
- ``zvshape_ros.rig``: the test-bed physics: pendulum, PI carriage, encoder, gyro (numpy/scipy).
- ``zvshape_ros.bag`` and ``zvshape_ros.analysis``: bags written and read without ROS; angle
  from gyro, residual, identification, reports.
- ``zvshape_ros.nodes`` and ``zvshape_ros.cli``: thin rclpy / argparse glue.
"""

__version__ = "0.1.0"
