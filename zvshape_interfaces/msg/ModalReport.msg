# Two-mode residual of one move (issue 13), made by the evaluator on a rig with a hook and
# a payload gyro: per angle and per mode, from a modal decomposition of the two angles
# (zvshape_ros.analysis.modal). Latched with depth 1, like ResidualReport.
std_msgs/Header header      # stamp: when the report was made
uint64 move_id              # [-] the move (MoveEvent.move_id)
string method               # shaping method of the move
string message              # empty if the evaluation succeeded, else why not (values NaN)
float64 duration            # [s] t_f of the move
string[] angles             # names of the angles, e.g. [hook, payload]
float64[] angle_residual    # [rad] per angle: largest swing right after t_f (its modal parts in phase)
float64[] angle_peak        # [rad] per angle: peak |angle| during the move, 0 <= t <= t_f
float64[] mode_frequencies  # [Hz] per mode: damped frequency f_d used in the decomposition
float64[] damping_ratios    # [-] per mode: damping ratio used in the decomposition
float64[] mode_residual     # [rad] per mode: amplitude at t_f in the angle that mode swings most
