"""Pure numpy/scipy shaping library (no rclpy): Veciana & Cardona's time-domain ZV method.

Public API
----------
Mode, design_move, Trajectory, model_response, predict, residual_amplitudes,
laplace_at_poles, sensitivity, feasible_slope, METHODS, UNSHAPED, USES, BASES,
ShapingError; for a MoveRequest: plan_request, Limits, Defaults, Plan (``request``);
a seeded request fuzzer and its check in ``fuzz``.
"""

from .core import BASES, UNSHAPED, Mode, base_kernel, first_spectral_zero
from .design import USES, Trajectory, build_kernel, design_move
from .errors import ShapingError
from .response import (feasible_slope, laplace_at_poles, model_response, predict,
                       proposed_slope_eq35, residual_amplitudes, sensitivity, zv_slope_eq31)
from .shapers import METHODS, Method
from .request import Defaults, Limits, Plan, plan_request

__all__ = ["BASES", "UNSHAPED", "USES", "METHODS", "Method", "Mode", "Trajectory", "ShapingError",
           "Defaults", "Limits", "Plan", "plan_request",
           "base_kernel", "build_kernel", "design_move", "feasible_slope", "first_spectral_zero",
           "laplace_at_poles", "model_response", "predict", "proposed_slope_eq35",
           "residual_amplitudes", "sensitivity", "zv_slope_eq31"]
