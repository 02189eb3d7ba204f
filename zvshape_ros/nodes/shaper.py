"""Shaper node: serves ``PlanMove`` with the full shaped trajectory and its predicted metrics.

The design is the shaping library's; this node only turns the request into library
arguments (filling the configured modes and defaults), checks the carriage limits and
answers. A bad request gets ``success = false`` and a message naming the field, its value
and the limit; the node keeps serving.
"""

import math

import numpy as np
from rclpy.node import Node

from zvshape_interfaces.msg import MoveRequest
from zvshape_interfaces.srv import PlanMove
from zvshape_ros import shaping
from zvshape_ros.nodes import common
from zvshape_ros.shaping.errors import ShapingError


#: library argument -> MoveRequest field, for error messages
REQUEST_FIELDS = {"rate": "sample_rate", "zeta": "damping_ratios", "fd": "mode_frequencies"}


def design_from_request(move, modes_default, defaults, limits):
    """Design the move a ``MoveRequest`` asks for and check it against the carriage limits.

    Parameters
    ----------
    move : zvshape_interfaces.msg.MoveRequest
    modes_default : list of shaping.Mode
        Used when the request gives no mode frequencies.
    defaults : dict
        ``method``, ``unshaped``, ``use``, ``sample_rate`` used for empty fields.
    limits : dict
        ``stroke_min``, ``stroke_max`` [m], ``max_velocity`` [m/s], ``max_acceleration`` [m/s^2],
        ``max_duration`` [s].

    Returns
    -------
    (shaping.Trajectory, list of shaping.Mode, dict)
        The trajectory (positions relative to ``move.start_position``), the modes used and
        the predicted metrics.

    Raises
    ------
    ShapingError
        Any field out of its range, or a designed move beyond the carriage limits.
    """
    freqs = list(move.mode_frequencies)
    zetas = list(move.damping_ratios)
    if freqs or zetas:
        if len(freqs) != len(zetas):
            raise ShapingError("damping_ratios", zetas,
                               f"the same length as mode_frequencies ({len(freqs)})")
        modes = []
        for k, (f, z) in enumerate(zip(freqs, zetas)):
            try:
                modes.append(shaping.Mode.from_damped(f, z))
            except ShapingError as err:
                name = {"fd": "mode_frequencies", "zeta": "damping_ratios"}.get(err.field, err.field)
                raise ShapingError(f"{name}[{k}]", err.value, err.limit, err.detail) from None
    else:
        modes = list(modes_default)
    for name in ("distance", "velocity_change", "duration", "unshaped_duration", "oat_delay",
                 "sample_rate", "start_position"):
        value = getattr(move, name)
        if not math.isfinite(value):
            raise ShapingError(name, value, "a finite number")
    for name in ("duration", "unshaped_duration", "oat_delay", "sample_rate"):
        if getattr(move, name) < 0:
            raise ShapingError(name, getattr(move, name), ">= 0 (0 selects the default)")
    if move.duration > limits["max_duration"]:
        raise ShapingError("duration", move.duration, f"<= {limits['max_duration']} s "
                           "(max_duration of the shaper)")
    if not limits["stroke_min"] <= move.start_position <= limits["stroke_max"]:
        raise ShapingError("start_position", move.start_position,
                           f"within the stroke [{limits['stroke_min']}, {limits['stroke_max']}] m")
    use = move.use or defaults["use"]
    kwargs = dict(
        unshaped=move.unshaped or defaults["unshaped"],
        use=use,
        modes=modes,
        rate=move.sample_rate or defaults["sample_rate"],
        duration=move.duration or None,
        unshaped_duration=move.unshaped_duration or None,
        oat_delay=move.oat_delay or None,
    )
    if use == MoveRequest.USE_ACCELERATION:
        kwargs["velocity_change"] = move.velocity_change
        if move.distance:
            kwargs["distance"] = move.distance
    else:
        kwargs["distance"] = move.distance
    try:
        traj = shaping.design_move(move.method or defaults["method"], **kwargs)
    except ShapingError as err:
        if err.field in REQUEST_FIELDS:  # name the request field the user actually set
            raise ShapingError(REQUEST_FIELDS[err.field], err.value, err.limit,
                               err.detail) from None
        raise
    absolute = move.start_position + traj.position
    low, high = float(np.min(absolute)), float(np.max(absolute))
    if low < limits["stroke_min"] - 1e-12 or high > limits["stroke_max"] + 1e-12:
        raise ShapingError("distance", move.distance,
                           f"a move inside the stroke [{limits['stroke_min']}, "
                           f"{limits['stroke_max']}] m", f"it would reach [{low:.4f}, {high:.4f}] m")
    if traj.peak_velocity > limits["max_velocity"]:
        raise ShapingError("duration", move.duration, "long enough for the velocity limit",
                           f"peak velocity {traj.peak_velocity:.3f} m/s > max_velocity "
                           f"{limits['max_velocity']} m/s")
    if traj.peak_acceleration > limits["max_acceleration"]:
        raise ShapingError("duration", move.duration, "long enough for the acceleration limit",
                           f"peak acceleration {traj.peak_acceleration:.3f} m/s^2 > "
                           f"max_acceleration {limits['max_acceleration']} m/s^2")
    predicted = shaping.predict(traj, modes)
    return traj, modes, predicted


class ShaperNode(Node):
    def __init__(self):
        super().__init__("zvshape_shaper")
        self.modes_f = common.param(self, "mode_frequencies", [1.42],
                                    "damped frequencies f_d of the modes to cancel [Hz]")
        self.modes_z = common.param(self, "damping_ratios", [0.15],
                                    "damping ratio of each mode [-], in [0, 1)")
        self.defaults = {
            "method": common.param(self, "default_method", "proposed",
                                   f"method for requests that leave it empty: {sorted(shaping.METHODS)}"),
            "unshaped": common.param(self, "default_unshaped", "versine",
                                     "unshaped function for requests that leave it empty"),
            "use": common.param(self, "default_use", "velocity",
                                "what the shape drives for requests that leave it empty"),
            "sample_rate": common.float_param(self, "sample_rate", 1000.0, 50.0, 100000.0,
                                              "trajectory sample rate [Hz]"),
        }
        self.limits = {
            "stroke_min": common.float_param(self, "stroke_min", -0.05, -100.0, 100.0,
                                             "lowest carriage position [m]"),
            "stroke_max": common.float_param(self, "stroke_max", 0.60, -100.0, 100.0,
                                             "highest carriage position [m]"),
            "max_velocity": common.float_param(self, "max_velocity", 1.5, 0.0, 100.0,
                                               "peak carriage velocity allowed [m/s]"),
            "max_acceleration": common.float_param(self, "max_acceleration", 20.0, 0.0, 1000.0,
                                                   "peak carriage acceleration allowed [m/s^2]"),
            "max_duration": common.float_param(self, "max_duration", 30.0, 0.0, 3600.0,
                                               "longest move accepted [s]"),
        }
        self.modes = [shaping.Mode.from_damped(f, z) for f, z in zip(self.modes_f, self.modes_z)]
        self.srv = self.create_service(PlanMove, common.PLAN_SERVICE, self.on_plan)
        self.get_logger().info(
            f"serving {common.PLAN_SERVICE}; modes f_d={list(self.modes_f)} Hz, "
            f"zeta={list(self.modes_z)}")

    def on_plan(self, request, response):
        try:
            traj, modes, predicted = design_from_request(
                request.move, self.modes, self.defaults, self.limits)
        except ShapingError as err:
            response.success = False
            response.message = str(err)
            self.get_logger().warning(f"refused: {err}")
            return response
        response.success = True
        response.message = ""
        response.trajectory = common.trajectory_to_msg(
            traj.t, request.move.start_position + traj.position, traj.velocity,
            traj.acceleration)
        response.trajectory.header.stamp = self.get_clock().now().to_msg()
        response.duration = float(traj.duration)
        response.unshaped_duration = float(traj.unshaped_duration or 0.0)
        response.sample_rate = float(traj.rate)
        response.distance = float(traj.position[-1] - traj.position[0])
        response.peak_velocity = float(traj.peak_velocity)
        response.peak_acceleration = float(traj.peak_acceleration)
        response.acceleration_sign_changes = int(traj.acceleration_sign_changes)
        response.predicted_peak = float(predicted["peak_transient"])
        response.predicted_residual = float(predicted["residual"])
        response.mode_frequencies = [float(m.fd) for m in modes]
        response.damping_ratios = [float(m.zeta) for m in modes]
        response.method, response.unshaped, response.use = traj.method, traj.unshaped, traj.use
        return response

    def spin(self):
        common.spin(self)

    def close(self):
        pass


def main(args=None):
    common.run_node(ShaperNode, args)


if __name__ == "__main__":
    main()
