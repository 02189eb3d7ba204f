# The MEASURED rig (rig_measured.yaml) with a feed-forward carriage (issue 13): the drive
# adds the setpoint velocity and tau x the setpoint acceleration to the PI output
# (u = kp e + ki S + v_sp + tau a_sp), as real servo drives do, so the carriage follows the
# command without the PI loop's lag. Everything else as in rig_measured.yaml; the paper's
# experiments keep the plain PI loop (feedforward: none) of that file.
rig:
  rate_hz: 1000.0          # [Hz] setpoint / sensor tick (sample-and-hold of setpoints)
  substeps: 10             # RK4 sub-steps per tick
  pendulum:
    mass: 36.20e-3         # [kg] Table 4
    inertia: 2.82e-6       # [kg m^2] Table 4
    fd: 1.42               # [Hz] measured damped frequency (Sec. 5)
    zeta: 0.15             # [-] measured damping ratio (Sec. 5)
    gravity: 9.81          # [m/s^2]
    nonlinear: true        # eq. (36) (sin/cos); false = eq. (37)
  carriage:
    model: pi              # pi: PI position loop on the encoder; ideal: exact tracking
    bandwidth_hz: 14.0     # [Hz] closed-loop -3 dB (Sec. 5: "measured frequency bandwidth of 14 Hz")
    motor_time_constant: 0.01  # [s] DC motor + belt + carriage as first-order velocity plant
    integral_ratio: 0.1    # [-] ki/kp = integral_ratio * 2 pi bandwidth_hz
    feedforward: full      # u += v_sp + tau a_sp (none = the paper's plain PI)
  encoder:
    lines_per_inch: 150    # Table 4, linear encoder
    edges_per_line: 4      # 2-channel quadrature: 600 counts/inch = 42.33 um
    quantise: true
  gyro:                    # ADXRS300 (datasheet) read by NI PCI-6036E
    scale_v_per_dps: 0.005 # [V/(deg/s)] Table 4
    range_dps: 300.0       # [deg/s] saturation, Table 4
    null_v: 2.5            # [V] zero-rate output (datasheet)
    noise_density_dps_rthz: 0.1  # [deg/s/sqrt(Hz)] datasheet
    bandwidth_hz: 40.0     # [Hz] first-order output filter (datasheet default capacitor); null = white
    bias_dps: 0.5          # [deg/s] null offset seen by the driver
    bias_random_dps: 0.1   # [deg/s] std of an extra seeded random offset per run
    adc_bits: 16           # PCI-6036E: 16 bit; null = unquantised
    adc_range_v: 5.0       # [V] bipolar +-5 V range (0.25..4.75 V signal fits; 153 uV = 0.031 deg/s)
