# What the evaluator found after one move (also in the ExecuteMove result).
# Latched with depth 1: a late joiner gets the newest report.
std_msgs/Header header     # stamp: when the report was made
uint64 move_id             # [-] the move (MoveEvent.move_id)
string method              # shaping method of the move
string message             # empty if the evaluation succeeded, else why it could not be made (values are then NaN)
float64 duration           # [s] t_f of the move
float64 residual_amplitude # [rad] amplitude at t_f of the damped sinusoid fitted over the residual window
float64 residual_peak      # [rad] peak |theta| inside the residual window
float64 peak_transient     # [rad] peak |theta| during the move, 0 <= t <= t_f
float64 settling_time      # [s] time after move start until |theta| stays below the settling threshold
float64 settling_threshold # [rad]
float64 identified_fd      # [Hz] damped frequency of the fitted free oscillation (NaN if not identifiable)
float64 identified_zeta    # [-] damping ratio of the fitted free oscillation (NaN if not identifiable)
float64 window_start       # [s] residual window start, from move start
float64 window_end         # [s] residual window end, from move start
float64 gyro_bias          # [rad/s] bias removed before integration
uint64 gyro_samples        # [-] gyro samples used
SetpointStats setpoint_stats
