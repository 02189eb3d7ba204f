# Parameters of the zvshape_ros node suite (ROS 2 params file; nodes read their own block).
# The launcher passes this file to every node; `-p name:=value` on top overrides.
zvshape_shaper:
  ros__parameters:
    mode_frequencies: [1.42]    # [Hz] damped frequencies f_d to cancel (paper, Sec. 5: measured)
    damping_ratios: [0.15]      # [-] zeta per mode
    default_method: proposed
    default_unshaped: versine
    default_use: velocity
    sample_rate: 1000.0         # [Hz]
    stroke_min: -0.05           # [m] carriage stroke
    stroke_max: 0.60            # [m]
    max_velocity: 1.5           # [m/s]
    max_acceleration: 20.0      # [m/s^2]
    max_duration: 30.0          # [s]

zvshape_player:
  ros__parameters:
    rate: 1000.0                # [Hz] setpoint stream
    settle_time: 3.0            # [s] observation after t_f
    pre_roll: 0.6               # [s] rest recorded before a move (gyro bias window is 0.5 s)
    rig_timeout: 1.0            # [s] no carriage state this long = rig lost (a restart takes longer)
    rig_wait: 5.0               # [s] a goal waits this long for a rig that is not up yet
    stop_time: 0.0              # [s] ZV-shaped stop ramp on cancel; 0 = 1/(2 f_d) + 0.2 s
    service_timeout: 5.0        # [s]
    late_threshold: 0.0005      # [s]
    max_catch_up: 0.05          # [s]
    start_position: 0.0         # [m]
    realtime_priority: 0        # SCHED_FIFO priority of the setpoint thread (needs root); 0 = off

zvshape_rig_simulator:
  ros__parameters:
    config: measured            # measured | table4 | ideal | path to a rig YAML
    clock: lockstep             # lockstep (deterministic) | realtime
    seed: 0
    start_position: 0.0         # [m]
    realtime_delay: 0.05        # [s] realtime clock: latency budget; = the player's max_catch_up
    publish_truth: false        # true: the true pendulum angle on /zvshape/rig/pendulum_truth (tests)

zvshape_evaluator:
  ros__parameters:
    rest_window: 0.5            # [s] gyro bias estimated over this rest before the move
    residual_window: 3.0        # [s] after t_f (capped by the player's settle_time)
    settling_threshold_deg: 0.5 # [deg]
    history: 60.0               # [s] gyro samples kept

zvshape_recorder:
  ros__parameters:
    bag_root: bags/runs         # one rosbag2 directory per run
    match_wait: 3.0             # [s] START answers once every topic is matched (or after this)
    report_wait: 2.0            # [s] STOP waits this long for the move's report
