"""Viewer node: a live view of the suite for Foxglove (WebSocket, ``foxglove-sdk``).

Serves the Foxglove WebSocket protocol on ``127.0.0.1:<port>`` (``port`` 0: a free one;
the port is in the log line ``live view on ws://127.0.0.1:PORT``) with JSON channels:

- ``/theta`` (θ from the evaluator), ``/carriage`` (measured position and velocity),
  ``/setpoint`` (what the player streams): the newest sample of each 1 kHz stream, taken
  ``view_rate`` times a second (50 Hz by default: a screen redraws at 60 Hz and θ swings
  at 1.4 Hz, so 1000 samples a second would only cost);
- ``/plan`` (the planned trajectory of each move, at most ``plan_points`` points),
  ``/move_event`` and ``/report`` (the evaluator's residual report), as they come.

Each message is logged at its ROS stamp, so Foxglove's time line is the suite's. The
1 kHz streams are polled on a node nobody spins (no callback per sample: the same
economy as the player's). Layout for the Foxglove app: ``config/foxglove_layout.json``.
"""

import math

from sensor_msgs.msg import JointState

from zvshape_interfaces.msg import MoveEvent, MovePlan, PendulumAngle, ResidualReport, Setpoint
from zvshape_ros import names
from zvshape_ros.nodes import common, qos
from zvshape_ros.nodes.parameters import ConfigError, Parameters

HOST = "127.0.0.1"     # the view never listens beyond this machine
EVENTS = {MoveEvent.STARTED: "started", MoveEvent.FINISHED: "finished",
          MoveEvent.CANCELLED: "cancelled", MoveEvent.ABORTED: "aborted",
          MoveEvent.STOPPED: "stopped"}
PHASES = {Setpoint.PHASE_HOLD: "hold", Setpoint.PHASE_PREROLL: "pre-roll",
          Setpoint.PHASE_MOVE: "move", Setpoint.PHASE_STOP: "stop"}


NUM = "number"


def _schema(**fields):
    return {"type": "object", "properties": {k: {"type": v} for k, v in fields.items()}}


CHANNELS = {
    "/theta": _schema(t=NUM, angle=NUM, angle_deg=NUM, rate=NUM),
    "/carriage": _schema(t=NUM, position=NUM, velocity=NUM),
    "/setpoint": _schema(t=NUM, position=NUM, velocity=NUM, acceleration=NUM, move_id="integer",
                         phase="string"),
    "/plan": {"type": "object", "properties": {
        "move_id": {"type": "integer"}, "method": {"type": "string"},
        "distance": {"type": "number"}, "duration": {"type": "number"},
        "t": {"type": "array", "items": {"type": "number"}},
        "position": {"type": "array", "items": {"type": "number"}},
        "velocity": {"type": "array", "items": {"type": "number"}}}},
    "/move_event": _schema(move_id="integer", event="string", method="string", duration=NUM,
                           distance=NUM, message="string"),
    "/report": _schema(move_id="integer", method="string", residual_amplitude_deg=NUM,
                       residual_peak_deg=NUM, peak_transient_deg=NUM, settling_time=NUM,
                       identified_fd=NUM, identified_zeta=NUM, message="string"),
}


STREAMS = ("/theta", "/carriage", "/setpoint")


def _num(x):
    """JSON has no NaN: None (null) instead."""
    x = float(x)
    return x if math.isfinite(x) else None


class ViewerNode(common.SuiteNode):
    def __init__(self):
        super().__init__(names.VIEWER_NODE)
        import foxglove

        self.params = p = Parameters(self)
        try:
            self.server = foxglove.start_server(name="zvshape", host=HOST, port=p["port"])
        except Exception as err:  # noqa: BLE001 - the sdk raises its own error types
            raise ConfigError(f"port = {p['port']}: cannot listen on {HOST}: {err}", "port",
                              p["port"]) from None
        # the decimated streams advertise their rate (channel metadata, in the advertise)
        rate = {"rate_hz": f"{p['view_rate']:g}"}
        self.channels = {topic: foxglove.Channel(topic, schema=schema,
                                                 metadata=rate if topic in STREAMS else None)
                         for topic, schema in CHANNELS.items()}
        self.logged = {topic: 0 for topic in CHANNELS}
        self.monitor = self.helper_node("_monitor")
        self._polled = [(self.monitor.create_subscription(msg_type, topic, lambda m: None,
                                                          qos.LATEST_QOS), fn)
                        for msg_type, topic, fn in (
                            (PendulumAngle, names.THETA_TOPIC, self._theta),
                            (JointState, names.CARRIAGE_TOPIC, self._carriage),
                            (Setpoint, names.SETPOINT_TOPIC, self._setpoint))]
        self.create_subscription(MovePlan, names.PLAN_TOPIC, self._plan, qos.STATE_QOS)
        self.create_subscription(MoveEvent, names.EVENT_TOPIC, self._event, qos.EVENT_QOS)
        self.create_subscription(ResidualReport, names.REPORT_TOPIC, self._report, qos.STATE_QOS)
        self._last = {}
        self.create_timer(1.0 / p["view_rate"], self._sample)
        self.get_logger().info(
            f"live view on ws://{HOST}:{self.server.port} (Foxglove: Open connection > Foxglove "
            f"WebSocket; layout config/foxglove_layout.json); 1 kHz streams at "
            f"{p['view_rate']:g} Hz")

    def _log(self, topic, data, stamp):
        self.channels[topic].log(data, log_time=common.stamp_ns(stamp))
        self.logged[topic] += 1

    # --- the 1 kHz streams, decimated: the newest sample at each view tick ---
    def _sample(self):
        for sub, fn in self._polled:
            taken = sub.handle.take_message(sub.msg_type, False)
            if taken is not None:
                stamp = common.stamp_ns(taken[0].header.stamp)
                if self._last.get(sub.topic_name) != stamp:   # a stream that stopped: no repeats
                    self._last[sub.topic_name] = stamp
                    fn(taken[0])

    def _theta(self, m):
        self._log("/theta", {"t": common.from_time_msg(m.header.stamp), "angle": _num(m.angle),
                             "angle_deg": _num(math.degrees(m.angle)), "rate": _num(m.rate)},
                  m.header.stamp)

    def _carriage(self, m):
        if m.position:
            self._log("/carriage", {"t": common.from_time_msg(m.header.stamp),
                                    "position": _num(m.position[0]),
                                    "velocity": _num(m.velocity[0]) if m.velocity else None},
                      m.header.stamp)

    def _setpoint(self, m):
        self._log("/setpoint", {"t": common.from_time_msg(m.header.stamp),
                                "position": _num(m.position), "velocity": _num(m.velocity),
                                "acceleration": _num(m.acceleration), "move_id": int(m.move_id),
                                "phase": PHASES.get(m.phase, str(m.phase))}, m.header.stamp)

    # --- per move ---
    def _plan(self, m):
        try:
            t, pos, vel, _ = common.trajectory_from_msg(m.trajectory)
        except ValueError as err:
            self.get_logger().warning(f"plan of move {m.move_id} not shown: {err}")
            return
        step = max(1, math.ceil(len(t) / self.params["plan_points"]))
        keep = list(range(0, len(t), step)) + ([len(t) - 1] if (len(t) - 1) % step else [])
        self._log("/plan", {"move_id": int(m.move_id), "method": m.request.method,
                            "distance": _num(m.request.distance),
                            "duration": _num(m.request.duration),
                            "t": [float(t[k]) for k in keep],
                            "position": [float(pos[k]) for k in keep],
                            "velocity": [float(vel[k]) for k in keep]}, m.header.stamp)

    def _event(self, m):
        self._log("/move_event", {"move_id": int(m.move_id), "event": EVENTS.get(m.event, str(m.event)),
                                  "method": m.method, "duration": _num(m.duration),
                                  "distance": _num(m.distance), "message": m.message},
                  m.header.stamp)

    def _report(self, m):
        self._log("/report", {"move_id": int(m.move_id), "method": m.method,
                              "residual_amplitude_deg": _num(math.degrees(m.residual_amplitude)),
                              "residual_peak_deg": _num(math.degrees(m.residual_peak)),
                              "peak_transient_deg": _num(math.degrees(m.peak_transient)),
                              "settling_time": _num(m.settling_time),
                              "identified_fd": _num(m.identified_fd),
                              "identified_zeta": _num(m.identified_zeta), "message": m.message},
                  m.header.stamp)

    def close(self):
        counts = ", ".join(f"{topic} {n}" for topic, n in self.logged.items())
        self.get_logger().info(f"messages logged: {counts}")
        self.server.stop()
        self.monitor.destroy_node()


def main(args=None):
    common.run_node(ViewerNode, args)


if __name__ == "__main__":
    main()
