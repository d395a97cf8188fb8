# What a robot shares over OWC each step (paper Sec. III-A): its position p_j, view direction d_j
# and self topological information S_j. The policy node publishes it; the OWC transceiver sends it.

std_msgs/Header header       # stamp: time of the state the beacon describes; frame_id: world frame
uint32 sender_id             # [-] index of the sending robot
float32 x                    # [m] sender position, world frame
float32 y                    # [m] sender position, world frame
float32 view_direction       # [rad] sender view direction, world frame, in [-pi, pi)
bool[] topology              # [-] S_j: one flag per entity m (M entries), true when j sees entity m
