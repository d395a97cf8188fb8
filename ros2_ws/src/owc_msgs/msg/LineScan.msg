# One horizontal line of a robot's RGB camera: the 1D observation of the paper (Fig. 3).
# Pixel k (0 = leftmost in the image) looks along view_direction + fov/2 - (k + 0.5) * fov / width.

std_msgs/Header header       # stamp: capture time (sim time in the sim twin); frame_id: the robot's camera frame
uint32 robot_id              # [-] index of the robot that took the scan
float32 fov                  # [rad] full horizontal field of view, centred on view_direction (0, 2*pi]
float32 view_direction       # [rad] world-frame direction of the optical axis at capture (the latest pose's; 0 before the first), in [-pi, pi)
uint32 width                 # [pixels] number of pixels W
float32[] rgb                # [0..1] intensity, width*3 values, R,G,B of pixel 0 first; sim-like after Sim2Real
bool sim2real_applied        # [-] true when the Sim2Real CNN mapped a real scan to sim-like colours
