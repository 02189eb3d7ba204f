# IDEAL rig, to check the theory end to end: linear pendulum of eq. (37) with the measured
# f_d = 1.42 Hz, zeta = 0.15 (m, I of Table 4; l, c derived as in rig_measured.yaml),
# carriage acceleration = setpoint acceleration (sample-and-hold per tick, so the player
# must send the acceleration feed-forward), no encoder quantisation, and a gyro without
# noise, bias, output filter or ADC quantisation (the +-300 deg/s saturation is kept).
rig:
  rate_hz: 1000.0
  substeps: 10
  pendulum:
    mass: 36.20e-3
    inertia: 2.82e-6
    fd: 1.42
    zeta: 0.15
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
