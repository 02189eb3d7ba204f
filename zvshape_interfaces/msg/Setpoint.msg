# One carriage setpoint. The player streams these at its rate (1 kHz) all the time:
# the held position between moves, the rest before a move (its pre-roll), the trajectory
# and, if a move is stopped early, the shaped stop ramp that replaces its rest.
uint8 PHASE_HOLD=0         # between moves (move_id 0)
uint8 PHASE_PREROLL=1      # rest before a move, already carrying its move_id (move_sample 0)
uint8 PHASE_MOVE=2         # the planned trajectory
uint8 PHASE_STOP=3         # a stop ramp spliced into the move (cancel, lost rig, shutdown)
std_msgs/Header header     # stamp: the intended time of this sample (stream epoch + seq / rate), not the send time
uint64 seq                 # [-] tick index of the stream, +1 per sample (gaps = lost setpoints)
uint64 move_id             # [-] id of the move (unique across restarts), 0 while holding between moves
uint64 move_sample         # [-] sample index within the move, 0 for its first (and while holding or in pre-roll)
uint8 phase                # one of PHASE_*
float64 position           # [m] carriage position setpoint
float64 velocity           # [m/s] carriage velocity setpoint (feed-forward)
float64 acceleration       # [m/s^2] carriage acceleration setpoint (feed-forward)
bool last                  # true on the final sample of a move
