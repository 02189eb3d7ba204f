# What the player is about to execute: the request as sent to the shaper (start_position
# and sample_rate filled in), the planned trajectory and the modes it was designed for.
# Published once per move before its pre-roll; latched with depth 1, so a late joiner
# (a viewer, `ros2 topic echo`) gets the newest plan.
std_msgs/Header header     # stamp: when the plan was published
uint64 move_id             # [-] the move (unique across restarts)
MoveRequest request        # as sent to the shaper
trajectory_msgs/JointTrajectory trajectory  # joint "carriage", absolute positions [m]
float64[] mode_frequencies # [Hz] damped frequencies the design cancels
float64[] damping_ratios   # [-]
float64 predicted_peak     # [m] peak |x| of the linear model during the move
float64 predicted_residual # [m] residual amplitude of the linear model after t_f
