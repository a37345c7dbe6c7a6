# One sampled setpoint of a minimum-jerk quintic trajectory.
# Positions are in the frame the UAV's navigation believes (see launch_notes.md).

std_msgs/Header header
# Number of the UAV.
uint16 uav_id
# Round whose target this trajectory flies to.
uint32 round
# Position, m.
geometry_msgs/Point position
# Velocity, m/s.
geometry_msgs/Vector3 velocity
# Acceleration, m/s^2.
geometry_msgs/Vector3 acceleration
# Jerk, m/s^3.
geometry_msgs/Vector3 jerk
# Whether the plan arrives at the predefined time or later, within the speed and
# acceleration limits (trajectory_node's limits.* parameters).
uint8 status
uint8 STATUS_ON_TIME=0
uint8 STATUS_STRETCHED=1
