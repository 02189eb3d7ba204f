# IDEAL carriage with the NONLINEAR pendulum of eq. (36) (issue 13, large swings): as
# rig_ideal.yaml (exact tracking, perfect gyro) but sin/cos kept, so what a linear design
# leaves at Experiment 2's ~20 deg swings is the nonlinearity alone.
rig:
  rate_hz: 1000.0
  substeps: 10
  pendulum:
    mass: 36.20e-3
    inertia: 2.82e-6
    fd: 1.42
    zeta: 0.15
    gravity: 9.81
    nonlinear: true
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
