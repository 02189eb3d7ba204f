"""Test-bed physics of Sec. 5 (numpy/scipy only): config loading and the 1 kHz simulator."""

from zvshape_ros.rig.config import (RIG_NAMES, CarriageConfig, EncoderConfig, GyroConfig, PendulumConfig,
                                    RigConfig, closed_loop_response, design_pi_gains, find_config,
                                    load_rig_config, rig_config_from_dict)
from zvshape_ros.rig.simulator import (SAMPLE_FIELDS, MoveTally, RigSample, RigSimulator, RigState,
                                       SetpointGuard, StampHold, move_seed, simulate)

__all__ = ["RIG_NAMES", "CarriageConfig", "EncoderConfig", "GyroConfig", "PendulumConfig", "RigConfig",
           "closed_loop_response", "design_pi_gains", "find_config", "load_rig_config", "rig_config_from_dict",
           "SAMPLE_FIELDS", "MoveTally", "RigSample", "RigSimulator", "RigState", "SetpointGuard", "StampHold",
           "move_seed", "simulate"]
