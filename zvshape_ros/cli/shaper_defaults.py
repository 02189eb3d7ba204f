"""The shaper node's default limits and request defaults, for the verbs that design
without a node (plan, shape): one set of defaults for every entry point.

They are read from the node's parameter table (``zvshape_ros.nodes.parameters``, which
imports no rclpy at module level), so ``zvshape plan`` refuses what the shaper would.
"""

import dataclasses


def shaper_parameters():
    """``{name: default}`` of the shaper node's parameters."""
    from zvshape_ros import names
    from zvshape_ros.nodes.parameters import defaults

    return defaults(names.SHAPER_NODE)


def limits(**overrides):
    """The shaper's default :class:`~zvshape_ros.shaping.request.Limits`, with ``overrides``
    (those given as None keep the default).

    Examples
    --------
    >>> lim = limits(max_acceleration=None)
    >>> lim.max_velocity, lim.max_acceleration, lim.max_samples
    (1.5, 20.0, 30001)
    """
    from zvshape_ros.shaping.request import Limits

    p = shaper_parameters()
    fields = {f.name: p[f.name] for f in dataclasses.fields(Limits) if f.name in p}
    fields.update({k: v for k, v in overrides.items() if v is not None})
    return Limits(**fields)


def request_defaults():
    """The shaper's default :class:`~zvshape_ros.shaping.request.Defaults` (method, unshaped,
    use, sample rate and the damped modes it designs for when a request names none).

    Examples
    --------
    >>> d = request_defaults()
    >>> d.method, round(d.modes[0].fd, 12), d.modes[0].zeta, d.sample_rate
    ('proposed', 1.42, 0.15, 1000.0)
    """
    from zvshape_ros.shaping import Mode
    from zvshape_ros.shaping.request import Defaults

    p = shaper_parameters()
    return Defaults(method=p["default_method"], unshaped=p["default_unshaped"],
                    use=p["default_use"], sample_rate=p["sample_rate"],
                    modes=tuple(Mode.from_damped(f, z) for f, z in
                                zip(p["mode_frequencies"], p["damping_ratios"])))
