# The recorder's heartbeat (5 Hz, best effort, volatile): what it is writing. A player
# that stops hearing it mid-move knows the recording is lost.
std_msgs/Header header
bool recording             # a bag is open
uint64 move_id             # [-] the move being recorded, 0 when idle
string bag_path            # folder of the open (or last) bag
uint64 messages            # [-] messages written to the open bag
string error               # empty, or why the recording failed (e.g. disk full); kept until the next START
