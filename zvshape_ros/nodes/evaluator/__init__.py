"""The evaluator node (:mod:`~zvshape_ros.nodes.evaluator.node`): the residual report of each
move, and on the two-mode crane the modal report (:mod:`~zvshape_ros.nodes.two_mode`, the
glue it shares with the rig simulator, which publishes the payload's gyro)."""
