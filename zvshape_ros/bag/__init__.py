"""Bag floor: rosbag2 bags (metadata.yaml + .mcap) written and read without a ROS graph.

It stands at the analysis floor: numpy, rosbags, mcap, yaml and ``zvshape_ros.names``,
never rclpy, the nodes or the CLI, so bags are analysed on laptops without ROS. Import
the submodule you need; this package imports nothing at import time.

- :mod:`zvshape_ros.bag.errors`: ``BagError``, ``BagWriteError``, ``BagWarning``.
- :mod:`zvshape_ros.bag.types`: the typestore (Jazzy plus ``zvshape_interfaces``),
  message type names, ``deserialize``.
- :mod:`zvshape_ros.bag.writer`: ``BagRecorder``, the recorder node's writer, and
  ``qos_profile``.
- :mod:`zvshape_ros.bag.recovery`: what a killed writer or a truncated file leaves.
- :mod:`zvshape_ros.bag.reader`: ``open_bag``, ``list_topics``, ``read_messages``.
- :mod:`zvshape_ros.bag.columns`: the fast column decoder of the 1 kHz streams.
- :mod:`zvshape_ros.bag.run`: ``load_run`` -> ``Run`` (numpy arrays), ``find_gaps``.
"""
