# One carriage setpoint. The player streams these at its rate (1 kHz) all the time:
# the held position between moves, the trajectory during a move.
std_msgs/Header header     # stamp: the intended time of this sample (stream epoch + seq / rate), not the send time
uint64 seq                 # [-] tick index of the stream, +1 per sample (gaps = lost setpoints)
uint32 move_id             # [-] id of the move this sample belongs to, 0 while holding between moves
uint64 move_sample         # [-] sample index within the move, 0 for its first (and while holding)
float64 position           # [m] carriage position setpoint
float64 velocity           # [m/s] carriage velocity setpoint (feed-forward)
float64 acceleration       # [m/s^2] carriage acceleration setpoint (feed-forward)
bool last                  # true on the final sample of a move
