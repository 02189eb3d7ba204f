# What the rig (simulator or driver) got of one move's setpoints, published once the rig
# has stepped past the move (on /zvshape/rig/move_stats). The evaluator copies it into the
# report's SetpointStats: received, and missing = planned - applied.
std_msgs/Header header
uint64 move_id             # [-] the move (Setpoint.move_id)
uint64 received            # [-] setpoints of the move that arrived (duplicates not counted)
uint64 applied             # [-] setpoints of the move the rig stepped with; the rest it missed
                           #     (lost in a sequence gap, or on the realtime clock too late)
uint64 refused             # [-] setpoints of the move not applied because they jumped further than
                           #     the rig's max_setpoint_step allows (the rig held its position)
string message             # why the rig ended the move itself ("" = the stream ran to its end), e.g.
                           #     its watchdog's stop: "link to the player lost at t = 4.02 s: ..."
