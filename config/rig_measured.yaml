# Simulated test bed of Veciana & Cardona, Sec. 5 -- DEFAULT: the rig as MEASURED.
#
# The paper measured f_d = 1.42 Hz and zeta = 0.15 on the real rig, while Table 4's printed
# values (m, I, l = 110 mm, c) give f0 = 1.50 Hz, zeta = 0.157 (see rig_table4.yaml).
# Here m and I are kept from Table 4 and f_d, zeta are given directly; the loader derives
# the effective mechanical values from the linearised eq. (37):
#   w0 = 2 pi fd / sqrt(1 - zeta^2)                    = 9.025 rad/s  (f0 = 1.436 Hz)
#   m w0^2 l^2 - m g l + I w0^2 = 0, larger root  ->  l = 0.1198 m   (effective length)
#   c = 2 zeta w0 (m l^2 + I)                          = 1.414e-3 N m s/rad
# i.e. the pendulum swings as if its centre of mass were ~9 % further from the pivot.
# Instead of fd/zeta you may give `length` and `damping` (one pair, not both).
#
# Units: SI unless the key says otherwise (dps = degrees per second).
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
    feedforward: none      # none (paper: plain PI, hence its input-output delay) | velocity | full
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
