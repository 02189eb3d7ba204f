"""Test-bed physics of Sec. 5 (numpy/scipy only): config loading and the 1 kHz simulator."""

from zvshape_ros.rig.config import (RIG_NAMES, CarriageConfig, EncoderConfig, GyroConfig, PendulumConfig,
                                    RigConfig, closed_loop_response, design_pi_gains, find_config,
                                    load_rig_config, rig_config_from_dict)
from zvshape_ros.rig.simulator import (SAMPLE_FIELDS, MoveTally, RigSample, RigSimulator, RigState,
                                       SetpointGuard, StampHold, move_seed, simulate)

from zvshape_ros.rig.double_pendulum import (DP_SAMPLE_FIELDS, DoublePendulumConfig,
                                             DoublePendulumRigConfig, DoublePendulumSimulator,
                                             DoubleRigSample, simulate_double)


def make_simulator(config, seed=0):
    """The simulator for a loaded config: :class:`DoublePendulumSimulator` for a two-mode
    crane (``double_pendulum`` section), else :class:`RigSimulator`."""
    if isinstance(config, DoublePendulumRigConfig):
        return DoublePendulumSimulator(config, seed)
    return RigSimulator(config, seed)


__all__ = ["DP_SAMPLE_FIELDS", "DoublePendulumConfig", "DoublePendulumRigConfig",
           "DoublePendulumSimulator", "DoubleRigSample", "simulate_double", "make_simulator",
           "RIG_NAMES", "CarriageConfig", "EncoderConfig", "GyroConfig", "PendulumConfig", "RigConfig",
           "closed_loop_response", "design_pi_gains", "find_config", "load_rig_config", "rig_config_from_dict",
           "SAMPLE_FIELDS", "MoveTally", "RigSample", "RigSimulator", "RigState", "SetpointGuard", "StampHold",
           "move_seed", "simulate"]
