"""The player node (:mod:`~zvshape_ros.nodes.player.node`): one move as a state machine
(:mod:`~zvshape_ros.nodes.player.machine`, its view and port of the node in
:mod:`~zvshape_ros.nodes.player.ports`, its answer in
:mod:`~zvshape_ros.nodes.player.outcome`) and the setpoint outputs it plays through (the
protocol in :mod:`~zvshape_ros.nodes.player.output`, the map of outputs in
:mod:`~zvshape_ros.nodes.player.outputs`).

Nothing is imported here: a child process started as ``python -m
zvshape_ros.nodes.player.stream_proc`` imports this package first.
"""
