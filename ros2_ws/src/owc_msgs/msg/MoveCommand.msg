# One step of the paper's action: turn to view direction theta, then move distance s along it.

std_msgs/Header header       # stamp: stamp of the observation (scan) this command answers
uint32 robot_id              # [-] index of the commanded robot
float32 theta                # [rad] new view direction, world frame, in [-pi, pi)
float32 distance             # [m] distance s to move along theta, in [0, S]
bool stop                    # [-] true: stop now and ignore theta and distance (e-stop, policy shutdown)
