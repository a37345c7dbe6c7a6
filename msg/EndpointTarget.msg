# The Monte Carlo endpoint target of one UAV for one round.

std_msgs/Header header
# Number of the UAV.
uint16 uav_id
# Round the target belongs to.
uint32 round
# Where the UAV believes it is (its latest fix), formation frame, m.
geometry_msgs/Point start
# Where it should arrive, formation frame, m.
geometry_msgs/Point target
# When it should arrive (the predefined time).
builtin_interfaces/Time arrival_time
# Sample mean of the paper's objective P1|rho'-R| + P2|theta'-theta*| at the target.
float64 expected_cost
# Fraction of samples for which the correction constraints (k1, k2) hold.
float64 constraint_probability
# Number of Monte Carlo samples.
uint32 samples
