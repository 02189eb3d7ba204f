# Published by the player when a move starts and when it ends (reliable, volatile:
# a notification, not state; a node that starts later never sees an old move's events).
uint8 STARTED=1
uint8 FINISHED=2
uint8 CANCELLED=3          # a cancel request: stopped with the shaped stop ramp
uint8 ABORTED=4            # a fault (rig lost, ...): stopped with the shaped stop ramp if it was moving
uint8 STOPPED=5            # the player was asked to shut down (SIGINT/SIGTERM): stopped with the ramp
std_msgs/Header header     # stamp: intended time of the move's first setpoint (all events of a move carry it)
uint64 move_id             # [-] unique across restarts
uint8 event                # one of the constants above
uint64 start_seq           # [-] stream seq of the move's first setpoint
string method              # shaping method of the move
float64 duration           # [s] planned t_f (ended early: up to rest after the stop ramp)
float64 start_position     # [m]
float64 distance           # [m] net travel (ended early: up to rest after the stop ramp)
float64 settle_time        # [s] how long the evaluator observes after t_f
float64 stop_time          # [s] from the move start: where the stop ramp began (ended early), else NaN
string message             # reason for CANCELLED / ABORTED / STOPPED, else empty
SetpointStats setpoint_stats  # player-side statistics (terminal events)
