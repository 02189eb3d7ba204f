# Two-mode crane (issue 13): a table-top overhead-crane rig of the kind used in
# double-pendulum input-shaping studies -- a carriage, a 0.30 m cable to a 100 g hook
# block, a 0.15 m rigging to a 300 g payload -- on the paper's carriage (PI loop, 14 Hz,
# 150 lines/inch encoder) with an ADXRS300 gyro on the hook and one on the payload.
#
# The modes follow from these parameters (linearised Lagrange equations, complex
# eigenproblem of the first-order system, see zvshape_ros/rig/double_pendulum.py):
#   mode 1 (hook and payload swing together):   f_d = 0.766 Hz, zeta = 0.014
#   mode 2 (hook against payload, -0.41 : 1):   f_d = 3.05 Hz,  zeta = 0.061
# Damping is viscous at the two pivots: cable_damping at the carriage (cable bending and
# air drag referred to the cable angle), rigging_damping at the hook (on the relative
# angle). Light, as on real cranes (1-5 %); not proportional, hence complex modes.
#
# Units: SI (dps = degrees per second).
rig:
  rate_hz: 1000.0
  substeps: 4               # RK4 sub-steps per tick (h = 0.25 ms: h w2 = 0.005)
  double_pendulum:
    hook_mass: 0.100          # [kg] hook block
    cable_length: 0.300       # [m] carriage pivot to hook
    payload_mass: 0.300       # [kg] payload (point mass)
    rigging_length: 0.150     # [m] hook to payload centre of mass
    cable_damping: 0.010      # [N m s/rad] at the carriage, on theta1
    rigging_damping: 0.0012   # [N m s/rad] at the hook, on theta2 - theta1
    gravity: 9.81
    nonlinear: true           # full Lagrange equations; false = linearised
  carriage:
    model: pi
    bandwidth_hz: 14.0
    motor_time_constant: 0.01
    integral_ratio: 0.1
    feedforward: none
  encoder:
    lines_per_inch: 150
    edges_per_line: 4
    quantise: true
  gyro:                       # each of the two gyros (independent noise and bias)
    scale_v_per_dps: 0.005
    range_dps: 300.0
    null_v: 2.5
    noise_density_dps_rthz: 0.1
    bandwidth_hz: 40.0
    bias_dps: 0.5
    bias_random_dps: 0.1
    adc_bits: 16
    adc_range_v: 5.0
