# Published by the player when a move starts, ends, is cancelled or aborted.
uint8 STARTED=1
uint8 FINISHED=2
uint8 CANCELLED=3
uint8 ABORTED=4
std_msgs/Header header     # stamp: intended time of the move's first setpoint (all events of a move carry it)
uint32 move_id             # [-]
uint8 event                # one of the constants above
uint64 start_seq           # [-] stream seq of the move's first setpoint
string method              # shaping method of the move
float64 duration           # [s] planned t_f (for CANCELLED: up to rest after the stop ramp)
float64 start_position     # [m]
float64 distance           # [m] planned net travel
float64 settle_time        # [s] how long the evaluator observes after t_f
string message             # reason for CANCELLED / ABORTED, else empty
SetpointStats setpoint_stats  # player-side statistics (FINISHED / CANCELLED / ABORTED)
