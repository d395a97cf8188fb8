# A beacon decoded at a receiver: published only when the transmitter was in the receiver's view
# and the frame's CRC checked. Link-quality counters are cumulative since the transceiver started.

std_msgs/Header header       # stamp: time the frame was decoded; frame_id: receiver's frame
uint32 receiver_id           # [-] index of the robot that received the frame
uint32 sender_id             # [-] index of the transmitting robot (from the payload)
uint32 seq                   # [-] sender's frame sequence number, wraps at 65536
builtin_interfaces/Time state_stamp  # [s] stamp of the state the beacon describes (sender's header.stamp)
float32 x                    # [m] sender position, world frame
float32 y                    # [m] sender position, world frame
float32 view_direction       # [rad] sender view direction, world frame, in [-pi, pi)
bool[] topology              # [-] S_j of the sender, one flag per entity m (M entries)
bool crc_ok                  # [-] CRC-16 of the optical frame checked (always true on owc/rx)
uint32 frames_ok             # [frames] frames decoded with a good CRC since start
uint32 crc_errors            # [frames] frames dropped for a bad CRC since start
uint32 decode_errors         # [frames] frames dropped for bad Manchester chips or framing since start
