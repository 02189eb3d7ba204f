"""The shaper node (:mod:`~zvshape_ros.nodes.shaper.node`): ``PlanMove`` and
``ShapeTrajectory`` (:mod:`~zvshape_ros.nodes.shaper.shape_service`), designed in the worker
processes of :mod:`~zvshape_ros.nodes.shaper.pool`, which run :mod:`zvshape_ros.jobs`.

Nothing is imported here: a worker started as ``python -m zvshape_ros.nodes.shaper.pool``
imports this package first.
"""
