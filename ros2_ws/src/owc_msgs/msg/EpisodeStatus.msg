# Published by the sim node (or the rig's referee) after every step. Landmark positions are ground
# truth for logging and plots only: no policy may subscribe to them.

std_msgs/Header header       # stamp: sim time of the step
string task                  # [-] simple_spread, predator_prey or keep_away
uint32 episode               # [-] episode counter since start
uint32 step                  # [steps] steps taken in this episode
uint32 max_steps             # [steps] episode length
bool done                    # [-] true on the last step of an episode
float32[] reward             # [-] reward of each agent at this step
float32 covered_fraction     # [0..1] fraction of landmarks with an agent on them (simple_spread)
bool success                 # [-] task success so far (capture, or adversary kept away)
float32[] landmark_x         # [m] landmark positions, world frame (logging only)
float32[] landmark_y         # [m]
