# Light on the optical channel in the sim twin: the Manchester chips one transmitter emits in its
# time slot (transceiver -> sim channel), or the chips a receiver's phototransistor saw
# (sim channel -> transceiver; overlapping transmitters add up, bit errors may flip chips).

std_msgs/Header header       # stamp: start of the slot
uint32 robot_id              # [-] transmitter (on light_out) or receiver (on light_in); never used to decode
uint32 slot                  # [-] TDMA slot index in which the chips were sent
float32 chip_rate            # [chips/s] Manchester chip rate (2x the bit rate)
uint32 n_chips               # [chips] number of valid chips in `chips`
uint8[] chips                # [0/1] one chip per element, light on = 1, in time order
