# One direction of arrival measured by a receiver.

# Sent in transmitter_id when the receiver was not told who transmitted (CUMCM 1(2)).
uint16 UNKNOWN_ID=65535

# Number of the transmitting UAV (FY00 is 0), or UNKNOWN_ID.
uint16 transmitter_id
# Direction of arrival, rad, in the receiver's body frame, counter-clockwise, in (-pi, pi].
float64 bearing
