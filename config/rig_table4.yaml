# Simulated test bed of Veciana & Cardona, Sec. 5 -- Table 4 AS PRINTED.
#   J = m l^2 + I = 4.408e-4 kg m^2, k = m g l = 3.906e-2 N m/rad
#   f0 = sqrt(k/J)/(2 pi) = 1.498 Hz, zeta = c/(2 sqrt(k J)) = 0.157, fd = 1.480 Hz
# 4-5 % above the f_d = 1.42 Hz measured on the real rig (rig_measured.yaml): use this
# config to see what such a frequency error does to a shaper designed for 1.42 Hz.
# Everything else as in rig_measured.yaml.
rig:
  rate_hz: 1000.0
  substeps: 10
  pendulum:
    mass: 36.20e-3         # [kg]
    inertia: 2.82e-6       # [kg m^2]
    length: 0.110          # [m]
    damping: 1.30e-3       # [N m/(rad/s)]
    gravity: 9.81
    nonlinear: true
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
  gyro:
    scale_v_per_dps: 0.005
    range_dps: 300.0
    null_v: 2.5
    noise_density_dps_rthz: 0.1
    bandwidth_hz: 40.0
    bias_dps: 0.5
    bias_random_dps: 0.1
    adc_bits: 16
    adc_range_v: 5.0
