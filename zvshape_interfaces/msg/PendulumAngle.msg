# Pendulum angle reconstructed by the evaluator from the gyro rate.
std_msgs/Header header     # stamp of the gyro sample
float64 angle              # [rad] theta, integral of the bias-corrected rate
float64 rate               # [rad/s] bias-corrected angular rate
float64 bias               # [rad/s] gyro bias estimated at rest before the move
