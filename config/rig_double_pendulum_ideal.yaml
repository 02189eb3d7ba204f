# IDEAL two-mode crane: rig_double_pendulum.yaml's hook and payload, linearised equations,
# exact carriage tracking (model: ideal) and gyros without noise, bias, filter or ADC, to
# check the two-mode designs end to end (as rig_ideal.yaml does for the single pendulum).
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
    nonlinear: false
  carriage:
    model: ideal
  encoder:
    lines_per_inch: 150
    edges_per_line: 4
    quantise: false
  gyro:
    scale_v_per_dps: 0.005
    range_dps: 300.0
    null_v: 2.5
    noise_density_dps_rthz: 0.0
    bandwidth_hz: null
    bias_dps: 0.0
    bias_random_dps: 0.0
    adc_bits: null
    adc_range_v: 5.0
