# One carriage setpoint, streamed by the player at the trajectory rate (1 kHz).
std_msgs/Header header     # stamp: the intended time of this sample (move start + seq / rate), not the send time
uint32 move_id             # [-] id of the move, unique within a player run
uint64 seq                 # [-] sample index within the move, 0 for the first
float64 position           # [m] carriage position setpoint
float64 velocity           # [m/s] carriage velocity setpoint (feed-forward)
float64 acceleration       # [m/s^2] carriage acceleration setpoint (feed-forward)
bool last                  # true on the final sample of the move
