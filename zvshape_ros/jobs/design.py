"""What a design worker does with one PlanMove job (ROS-free: numpy and the library only).

A job is a plain dict -- the request fields, the shaper's defaults and limits -- and the
outcome a plain tuple, so both cross the process boundary by pickling:

- ``("ok", dict)``: arrays ``t``, ``position`` (relative to the start), ``velocity``,
  ``acceleration`` and the PlanMove response's scalar fields;
- ``("refused", field, message)``: an :class:`~zvshape_ros.errors.InputError`;
- ``("failed", message)``: anything else (out of memory, an unexpected error).
"""

import time
import traceback

from zvshape_ros.shaping import Mode
from zvshape_ros.errors import InputError
from zvshape_ros.shaping.modes import MEASURED_MODE
from zvshape_ros.shaping.request import REQUEST_FIELDS, Defaults, Limits, plan_request

#: A small job run once when a worker starts, so the first real request does not pay for
#: the library's lazy imports and first-call set-up.
WARM_UP = {"fields": dict(REQUEST_FIELDS, distance=0.1, duration=1.0),
           "defaults": {"method": "proposed", "unshaped": "versine", "use": "velocity",
                        "sample_rate": 1000.0, "mode_frequencies": [MEASURED_MODE.fd],
                        "damping_ratios": [MEASURED_MODE.zeta]},
           "limits": {"stroke_min": -1.0, "stroke_max": 1.0, "max_velocity": 10.0,
                      "max_acceleration": 100.0, "max_duration": 30.0,
                      "max_sample_rate": 10000.0, "max_samples": 30001, "max_modes": 4}}


def run_job(job):
    """Design one job; never raises."""
    if job.get("kind") == "shape":  # ShapeTrajectory
        from zvshape_ros.jobs.shape import run_shape_job
        return run_shape_job(job)

    start = time.perf_counter()
    try:
        d = job["defaults"]
        defaults = Defaults(method=d["method"], unshaped=d["unshaped"], use=d["use"],
                            sample_rate=d["sample_rate"],
                            modes=tuple(Mode.from_damped(f, z) for f, z in
                                        zip(d["mode_frequencies"], d["damping_ratios"])))
        plan = plan_request(job["fields"], defaults, Limits(**job["limits"]))
    except InputError as err:
        return ("refused", err.field, str(err))
    except MemoryError:
        return ("failed", "the design needed more memory than a design process may use; ask "
                          "for fewer samples or modes")
    except Exception:  # noqa: BLE001 - the answer names it; the worker lives on
        last = traceback.format_exc().strip().splitlines()[-1]
        return ("failed", f"the design failed ({last[:200]}); please report this request")
    traj, predicted = plan.trajectory, plan.predicted
    return ("ok", {
        "t": traj.t, "position": traj.position, "velocity": traj.velocity,
        "acceleration": traj.acceleration, "duration": traj.duration,
        "unshaped_duration": traj.unshaped_duration or 0.0, "sample_rate": traj.rate,
        "distance": float(traj.position[-1] - traj.position[0]),
        "peak_velocity": traj.peak_velocity, "peak_acceleration": traj.peak_acceleration,
        "acceleration_sign_changes": traj.acceleration_sign_changes,
        "predicted_peak": float(predicted["peak_transient"]),
        "predicted_residual": float(predicted["residual"]),
        "mode_frequencies": [float(m.fd) for m in plan.modes],
        "damping_ratios": [float(m.zeta) for m in plan.modes],
        "method": traj.method, "unshaped": traj.unshaped, "use": traj.use,
        "design_time": time.perf_counter() - start})

