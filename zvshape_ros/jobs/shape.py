"""What a design worker does with one ShapeTrajectory job (ROS-free: the library only).

A job is a plain dict -- the trajectory as Python lists, the request's options with the
shaper's defaults already applied, the limits -- and the outcome a plain tuple, as for
PlanMove (:mod:`zvshape_ros.jobs.design`):

- ``("ok", dict)``: arrays ``t``, ``positions``, ``velocities``, ``accelerations`` (or
  None) and the response's scalar fields;
- ``("refused", field, message)``; ``("failed", message)``.
"""

import traceback

from zvshape_ros.errors import InputError
from zvshape_ros.shaping.filter import check_trajectory, shape_path
from zvshape_ros.shaping.modes import Mode
from zvshape_ros.shaping.request import Limits


def run_shape_job(job):
    """Shape one job; never raises."""
    try:
        limits = Limits(**job["limits"])
        times, pos = check_trajectory(job["joint_names"], job["points"], job["joints"],
                                      limits.max_samples)
        freqs, zetas = job["mode_frequencies"], job["damping_ratios"]
        if len(freqs) != len(zetas):
            raise InputError("damping_ratios", zetas, f"{len(freqs)} values, one per "
                             "mode_frequencies")
        modes = []
        for i, (f, z) in enumerate(zip(freqs, zetas)):
            try:
                modes.append(Mode.from_damped(f, z))
            except InputError as err:
                name = "damping_ratios" if err.field == "zeta" else "mode_frequencies"
                raise InputError(f"{name}[{i}]", err.value, err.limit, err.detail) from None
        delay = job["oat_delay"] or None
        if delay is not None and job["method"] != "oat":
            raise InputError("oat_delay", delay, "0 for methods other than oat")
        sp = shape_path(times, pos, job["method"], modes, job["sample_rate"], limits,
                        base=job["base"], oat_delay=delay)
    except InputError as err:
        return ("refused", err.field, str(err))
    except MemoryError:
        return ("failed", "shaping needed more memory than a design process may use; send "
                          "fewer points or ask for a lower sample_rate")
    except Exception:  # noqa: BLE001 - the answer names it; the worker lives on
        last = traceback.format_exc().strip().splitlines()[-1]
        return ("failed", f"shaping failed ({last[:200]}); please report this request")
    return ("ok", {"t": sp.t, "positions": sp.positions, "velocities": sp.velocities,
                   "accelerations": sp.accelerations, "added_duration": sp.added_duration,
                   "input_duration": sp.input_duration, "duration": sp.duration,
                   "sample_rate": sp.rate, "correction": sp.correction,
                   "mode_frequencies": [m.fd for m in sp.modes],
                   "damping_ratios": [m.zeta for m in sp.modes], "method": sp.method})
