"""Shaper node: serves ``PlanMove`` with the full shaped trajectory and its predicted metrics.

The design is the shaping library's (:func:`zvshape_ros.shaping.request.plan_request`:
request fields -> library arguments, every limit checked before work is done); this node
runs it in worker processes with a time limit (:class:`~zvshape_ros.nodes.shaper.pool.DesignPool`)
and answers. A bad request gets ``success = false`` and a message naming the field, its
value and the limit; a request beyond what the shaper can take at once gets "busy". The
node never dies on input and keeps serving.

The service callback is a coroutine: requests are taken from DDS as they come (so the
request queue never overflows silently) and wait for their design without holding the
executor.
"""

import time

from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.executors import SingleThreadedExecutor
from rclpy.task import Future

from zvshape_interfaces.srv import PlanMove
from zvshape_ros import names
from zvshape_ros.nodes import common, qos, trajmsg
from zvshape_ros.nodes.shaper.pool import DesignPool
from zvshape_ros.nodes.parameters import ConfigError, Parameters
from zvshape_ros.nodes.shaper.shape_service import ShapeServer
from zvshape_ros.shaping.request import REQUEST_FIELDS as _DESIGN_FIELDS

#: MoveRequest fields passed to the design (everything but nested messages): the ones the
#: library's ``plan_request`` reads.
REQUEST_FIELDS = tuple(_DESIGN_FIELDS)
LIMIT_PARAMS = ("stroke_min", "stroke_max", "max_velocity", "max_acceleration", "max_duration",
                "max_sample_rate", "max_samples", "max_modes")
#: Longest the node waits at start-up for a design process to answer ready (s), then stops
#: with a ConfigError. A process loads numpy and the library and designs one warm-up move:
#: about 1 s on a quiet machine, several s on a loaded one; what has not answered in 60 s
#: will not (a broken install, the memory limit), and the node must not hang unseen.
DESIGN_START_TIMEOUT = 60.0


def request_fields(move):
    """A ``MoveRequest`` as a plain dict (picklable, for the design worker)."""
    out = {}
    for name in REQUEST_FIELDS:
        value = getattr(move, name)
        out[name] = [float(v) for v in value] if name in ("mode_frequencies", "damping_ratios") \
            else value
    return out


def check_shaper_params(p):
    """Cross-checks of the shaper's parameters (a reason, or "").

    The two mode lists may disagree in length for a while: rclpy applies the parameters of
    one ``SetParameters`` call (``ros2 param load``, ``ros2 param set``) one at a time, so
    changing the number of modes always passes through lists of unequal length. Requests
    that use the shaper's modes are refused meanwhile (:func:`default_modes_problem`).
    """
    if not p["stroke_min"] < p["stroke_max"]:
        return (f"stroke_min = {p['stroke_min']!r}: must be below stroke_max = "
                f"{p['stroke_max']!r}")
    for name in ("mode_frequencies", "damping_ratios"):
        n = len(p[name])
        if not 1 <= n <= p["max_modes"]:
            return f"{name} has {n} values: must be 1 to max_modes = {p['max_modes']}"
    if p["sample_rate"] > p["max_sample_rate"]:
        return (f"sample_rate = {p['sample_rate']!r}: must be <= max_sample_rate = "
                f"{p['max_sample_rate']!r}")
    return ""


def default_modes_problem(p):
    """Why the shaper's own modes (parameters ``mode_frequencies``, ``damping_ratios``)
    cannot be designed for -- the two lists disagree in length -- or ""."""
    nf, nz = len(p["mode_frequencies"]), len(p["damping_ratios"])
    if nf == nz:
        return ""
    return (f"the shaper's parameters mode_frequencies and damping_ratios hold {nf} and {nz} "
            "values: set the other one too (`ros2 param load` of a file with both sets both); "
            "until then a request must give its own modes")


class ShaperNode(common.SuiteNode):
    def __init__(self):
        super().__init__(names.SHAPER_NODE)
        self.params = Parameters(self, check=check_shaper_params, on_change=self._on_change)
        nf, nz = len(self.params["mode_frequencies"]), len(self.params["damping_ratios"])
        if nf != nz:                # a parameters file or -p sets both at once
            raise ConfigError(f"damping_ratios has {nz} values and mode_frequencies {nf}: must "
                              "be as many", "damping_ratios")
        self.pool = DesignPool(self.params["design_workers"], self.params["design_timeout"],
                               logger=self.get_logger())
        self._closing = False
        # advertised once a design process can answer: a client that sees the service
        # gets its answer promptly (a design process loads the library in about 1 s)
        deadline = time.monotonic() + DESIGN_START_TIMEOUT
        while not self.pool.wait_ready(0.1):
            # (the workers die with this process: PR_SET_PDEATHSIG, EOF on their sockets)
            if common.stop_requested():      # Ctrl-C while starting: exit cleanly, now
                raise KeyboardInterrupt
            if time.monotonic() > deadline:
                raise ConfigError("the design processes did not start within "
                                  f"{DESIGN_START_TIMEOUT:g} s")
        self._cb = ReentrantCallbackGroup()
        self.srv = self.create_service(PlanMove, names.PLAN_SERVICE, self.on_plan,
                                       qos_profile=qos.SERVICE_QOS, callback_group=self._cb)
        self.shape = ShapeServer(self, self.pool, self._cb, LIMIT_PARAMS)  # ShapeTrajectory and the filter
        self.get_logger().info(
            f"serving {self.resolved(names.PLAN_SERVICE)}; modes f_d={self.params['mode_frequencies']} Hz, "
            f"zeta={self.params['damping_ratios']}; {self.params['design_workers']} design "
            f"processes, design_timeout {self.params['design_timeout']:g} s")

    def _on_change(self, changed):
        if "design_timeout" in changed:
            self.pool.timeout = self.params["design_timeout"]
        self.get_logger().info("parameters changed: " + ", ".join(
            f"{n} = {self.params[n]!r}" for n in changed) + " (apply from the next request)")
        why = default_modes_problem(self.params)
        if why:
            self.get_logger().warning(why)

    def modes_problem(self, freqs, zetas):
        """Why a request giving the modes ``freqs``, ``zetas`` (none: the shaper's) cannot be
        designed before it reaches a design process, or ""."""
        return "" if len(freqs) or len(zetas) else default_modes_problem(self.params)

    def job(self, move):
        p = self.params
        return {"fields": request_fields(move),
                "defaults": {"method": p["default_method"], "unshaped": p["default_unshaped"],
                             "use": p["default_use"], "sample_rate": p["sample_rate"],
                             "mode_frequencies": list(p["mode_frequencies"]),
                             "damping_ratios": list(p["damping_ratios"])},
                "limits": {k: p[k] for k in LIMIT_PARAMS}}

    async def on_plan(self, request, response):
        if self._closing:
            return self._refuse(response, "the shaper is shutting down; retry when it is back")
        if self.pool.pending() >= self.params["max_pending"]:
            return self._refuse(response, f"the shaper is busy: {self.pool.pending()} requests "
                                          f"pending (max_pending = {self.params['max_pending']}); "
                                          "retry later")
        why = self.modes_problem(request.move.mode_frequencies, request.move.damping_ratios)
        if why:
            return self._refuse(response, why, "mode_frequencies")
        future = Future(executor=self.executor)
        future.add_done_callback(lambda _: None)  # completing it from a pool thread wakes us
        self.pool.submit(self.job(request.move), future.set_result)
        outcome = await future
        if outcome[0] == "ok":
            return self._answer(request, response, outcome[1])
        return self._refuse(response, outcome[-1], outcome[1] if outcome[0] == "refused" else "")

    def _refuse(self, response, message, field=""):
        response.success = False
        response.message = message
        response.field = field or ""
        self.get_logger().warning(f"refused: {message}")
        return response

    def _answer(self, request, response, d):
        response.success = True
        response.message = ""
        position = request.move.start_position + d["position"]
        trajmsg.fill_plan_arrays(response, d["t"], position, d["velocity"], d["acceleration"])
        if not request.arrays_only:
            response.trajectory = trajmsg.trajectory_to_msg(d["t"], position, d["velocity"],
                                                            d["acceleration"])
        response.trajectory.joint_names = [names.JOINT]
        response.trajectory.header.stamp = self.get_clock().now().to_msg()
        for key in ("duration", "unshaped_duration", "sample_rate", "distance", "peak_velocity",
                    "peak_acceleration", "predicted_peak", "predicted_residual"):
            setattr(response, key, float(d[key]))
        response.acceleration_sign_changes = int(d["acceleration_sign_changes"])
        response.mode_frequencies = [float(f) for f in d["mode_frequencies"]]
        response.damping_ratios = [float(z) for z in d["damping_ratios"]]
        response.method, response.unshaped, response.use = d["method"], d["unshaped"], d["use"]
        return response

    def spin(self):
        common.spin(self, SingleThreadedExecutor(context=self.context))

    def begin_shutdown(self):
        self._closing = True

    def close(self):
        self.pool.close()


def main(args=None):
    common.run_node(ShaperNode, args)


if __name__ == "__main__":
    main()
