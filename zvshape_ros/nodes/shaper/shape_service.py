"""The shaper's ShapeTrajectory service and trajectory filter: thin glue.

Both take a ``trajectory_msgs/JointTrajectory``, hand it as plain lists to a design
worker of the shaper's pool (:mod:`zvshape_ros.jobs.shape`: the shaping library's
``filter``, with the time limit ``design_timeout``) and answer with the shaped
trajectory: the service with ok/refusal, field and reason; the filter (subscribes to
``names.SHAPE_IN_TOPIC``, publishes on ``names.SHAPE_OUT_TOPIC``) publishes the shaped
trajectory, or logs the refusal and publishes nothing. The filter uses the shaper's
parameters (``default_method``, ``mode_frequencies``, ``damping_ratios``,
``sample_rate``); the output keeps the input's header (its stamp is the trajectory's
time reference, as for a JointTrajectoryController).
"""

from builtin_interfaces.msg import Duration as DurationMsg
from rclpy.task import Future
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from zvshape_interfaces.srv import ShapeTrajectory
from zvshape_ros import names
from zvshape_ros.nodes import qos

#: The filter's topics: commands, volatile, reliable (a lost trajectory is a lost move).
FILTER_QOS = qos.COMMAND_QOS


def _seconds(d):
    return d.sec + d.nanosec * 1e-9


def _duration(seconds):
    ns = int(round(seconds * 1e9))
    return DurationMsg(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def to_msg(header, joint_names, d):
    """The worker's arrays as a JointTrajectory with ``header`` and ``joint_names``."""
    msg = JointTrajectory(header=header, joint_names=list(joint_names))
    acc = d["accelerations"]
    rows = zip(d["t"].tolist(), d["positions"].tolist(), d["velocities"].tolist(),
               acc.tolist() if acc is not None else [[]] * len(d["t"]))
    msg.points = [JointTrajectoryPoint(positions=p, velocities=v, accelerations=a,
                                       time_from_start=_duration(t)) for t, p, v, a in rows]
    return msg


class ShapeServer:
    """Serves ``names.SHAPE_SERVICE`` and runs the filter for ``node`` on ``pool``, with the
    node's parameters named ``limit_params`` as the limits (PlanMove's)."""

    def __init__(self, node, pool, callback_group, limit_params):
        self.node, self.pool, self.limit_params = node, pool, tuple(limit_params)
        self.srv = node.create_service(ShapeTrajectory, names.SHAPE_SERVICE, self.on_shape,
                                       qos_profile=qos.SERVICE_QOS, callback_group=callback_group)
        self.pub = node.create_publisher(JointTrajectory, names.SHAPE_OUT_TOPIC, FILTER_QOS)
        self.sub = node.create_subscription(JointTrajectory, names.SHAPE_IN_TOPIC, self.on_topic,
                                            FILTER_QOS, callback_group=callback_group)

    def job(self, traj, method="", base="", freqs=(), zetas=(), rate=0.0, oat_delay=0.0):
        p = self.node.params
        return {"kind": "shape", "joint_names": list(traj.joint_names),
                "points": [(_seconds(q.time_from_start), list(q.positions), list(q.velocities))
                           for q in traj.points],
                "joints": list(p["shape_joints"]), "method": method or p["default_method"],
                "base": base or "pulse",
                "mode_frequencies": [float(f) for f in freqs] if len(freqs) or len(zetas)
                else list(p["mode_frequencies"]),
                "damping_ratios": [float(z) for z in zetas] if len(freqs) or len(zetas)
                else list(p["damping_ratios"]),
                "sample_rate": rate or p["sample_rate"], "oat_delay": oat_delay,
                "limits": {k: p[k] for k in self.limit_params}}

    async def _run(self, job, freqs=(), zetas=()):
        why = self.node.modes_problem(freqs, zetas)
        if why:
            return ("refused", "damping_ratios", why)
        if self.pool.pending() >= self.node.params["max_pending"]:
            return ("refused", "", f"the shaper is busy: {self.pool.pending()} requests pending "
                                   f"(max_pending = {self.node.params['max_pending']}); retry later")
        future = Future(executor=self.node.executor)
        future.add_done_callback(lambda _: None)  # completing it from a pool thread wakes us
        self.pool.submit(job, future.set_result)
        return await future

    async def on_shape(self, request, response):
        r = request
        outcome = await self._run(self.job(r.trajectory, r.method, r.base, r.mode_frequencies,
                                           r.damping_ratios, r.sample_rate, r.oat_delay),
                                  r.mode_frequencies, r.damping_ratios)
        if outcome[0] != "ok":
            response.success, response.message = False, outcome[-1]
            response.field = outcome[1] if outcome[0] == "refused" else ""
            self.node.get_logger().warning(f"shape_trajectory refused: {outcome[-1]}")
            return response
        d = outcome[1]
        response.success = True
        response.trajectory = to_msg(r.trajectory.header, r.trajectory.joint_names, d)
        for key in ("added_duration", "input_duration", "duration", "sample_rate", "correction"):
            setattr(response, key, float(d[key]))
        response.mode_frequencies = [float(f) for f in d["mode_frequencies"]]
        response.damping_ratios = [float(z) for z in d["damping_ratios"]]
        response.method = d["method"]
        return response

    async def on_topic(self, msg):
        outcome = await self._run(self.job(msg))
        if outcome[0] != "ok":
            self.node.get_logger().warning(f"{names.SHAPE_IN_TOPIC}: not shaped: {outcome[-1]}")
            return
        self.pub.publish(to_msg(msg.header, msg.joint_names, outcome[1]))
