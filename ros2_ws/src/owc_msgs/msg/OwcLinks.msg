# Which robot hears which over the optical channel in the sim twin's current state (the core's
# owc_links: Tx inside Rx's receiver FOV with line of sight; every pair for comm full, none for
# none). The sim node publishes it on /owc/links, latched, whenever it changes; the MCU bridge
# turns it into the simulated MCUs' optical gates.

std_msgs/Header header       # stamp: sim time of the state from which these links hold (its tick); frame_id: world frame
uint32 n_robots              # [robots] N: rows (receivers) and columns (transmitters) of heard
uint8[] heard                # [0/1] N x N row-major: heard[rx * N + tx] = 1 when rx receives tx's light (diagonal 1)
