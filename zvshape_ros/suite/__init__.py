"""What starts the node suite and talks to it from outside, none of it a node: the
launcher (:mod:`~zvshape_ros.suite.launcher`), the client of its services and action
(:mod:`~zvshape_ros.suite.client`) and the bag replayer (:mod:`~zvshape_ros.suite.replayer`)."""
