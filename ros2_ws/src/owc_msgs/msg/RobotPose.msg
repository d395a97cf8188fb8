# A robot's pose on the field, world frame: the sim's state, or the toio mat pose mapped to metres.

std_msgs/Header header       # stamp: measurement time; frame_id: world frame
uint32 robot_id              # [-] index of the robot
float32 x                    # [m] position, world frame
float32 y                    # [m] position, world frame
float32 heading              # [rad] body heading, world frame, in [-pi, pi)
float32 view_direction       # [rad] camera / receiver direction, world frame, in [-pi, pi)
bool valid                   # [-] false when the position is lost (toio lifted off the mat)
