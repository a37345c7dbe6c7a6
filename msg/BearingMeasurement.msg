# The bearings one receiver measured in one round.

std_msgs/Header header
# Number of the receiving UAV.
uint16 receiver_id
# Round the measurement belongs to (see LeaderAssignment.round).
uint32 round
# One entry per transmitter heard.
Bearing[] bearings
# 1-sigma bearing noise, rad.
float64 bearing_stddev
