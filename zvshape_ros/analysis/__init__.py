"""Analysis floor: angle from gyro, residual evaluation, identification and reports.

Import the submodule you need; this package imports nothing at import time, so loading
``zvshape_ros.analysis.theta`` in the 1 kHz evaluator does not pull in scipy or bag code.

- :mod:`zvshape_ros.analysis.theta`: ``GyroIntegrator`` / ``integrate_gyro`` (numpy only),
  shared by the live evaluator and bag analysis.
- :mod:`zvshape_ros.analysis.residual`: ``evaluate_move`` -> ``MoveEvaluation``.
- :mod:`zvshape_ros.analysis.identify`: ``identify_free_oscillation``, ``write_modes_yaml``.
- :mod:`zvshape_ros.analysis.report`: one move's report from gyro samples (live and from bags).
- :mod:`zvshape_ros.analysis.analyze`: what ``zvshape analyze`` computes from bags.
- :mod:`zvshape_ros.analysis.render`: its text, Markdown tables and report, and JSON.
- :mod:`zvshape_ros.analysis.plots`: every figure of the project (matplotlib, lazily).
"""
