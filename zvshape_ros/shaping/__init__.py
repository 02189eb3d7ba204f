"""Pure numpy/scipy shaping library (no rclpy): Veciana & Cardona's time-domain ZV method.

Public API
----------
Mode, MEASURED_MODE (the default mode), design_move, Trajectory, model_response, predict,
residual_amplitudes, laplace_at_poles, sensitivity, feasible_slope, METHODS, UNSHAPED, USES,
BASES;
for a MoveRequest: plan_request, Limits, Defaults, Plan (``request``); a seeded
request fuzzer and its check in ``fuzz``.  Everything refused raises the project's one
error type, :class:`zvshape_ros.errors.InputError`.
"""

import importlib

#: Where each public name lives. Imported on first use (PEP 562), so a node that needs
#: only ``METHODS`` does not import the design modules.  (The library imports numpy only:
#: ``_numeric`` replaces scipy's brentq, fsolve, lfilter and expm, which
#: cost ~0.9 s of imports, several s under load.)
_HOME = {
    "design": ("USES", "Trajectory", "design_move"),
    "kernels": ("BASES", "base_kernel", "first_spectral_zero"),
    "modes": ("MEASURED_MODE", "Mode"),
    "response": ("feasible_slope", "laplace_at_poles", "model_response", "predict",
                 "proposed_slope_eq35", "residual_amplitudes", "sensitivity", "zv_slope_eq31"),
    "shapers": ("METHODS", "Method", "build_kernel"),
    "request": ("Defaults", "Limits", "Plan", "plan_request"),
    "unshaped": ("UNSHAPED",),
}
_MODULE_OF = {name: module for module, names in _HOME.items() for name in names}

__all__ = ["BASES", "UNSHAPED", "USES", "METHODS", "MEASURED_MODE", "Method", "Mode", "Trajectory",
           "Defaults", "Limits", "Plan", "plan_request",
           "base_kernel", "build_kernel", "design_move", "feasible_slope", "first_spectral_zero",
           "laplace_at_poles", "model_response", "predict", "proposed_slope_eq35",
           "residual_amplitudes", "sensitivity", "zv_slope_eq31"]


def __getattr__(name):
    module = _MODULE_OF.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(__all__))
