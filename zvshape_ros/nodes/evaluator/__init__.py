"""The evaluator node (:mod:`~zvshape_ros.nodes.evaluator.node`): the residual report of each
move, and on the two-mode crane the modal report (:mod:`~zvshape_ros.nodes.evaluator.two_mode`,
whose payload gyro the rig simulator publishes)."""
