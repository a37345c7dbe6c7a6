# Ground truth of the fake formation: where the simulated UAVs truly are and how
# far the formation is from its slots. Only fake_formation_node publishes it (a
# real formation has no such topic); for tests, the demo, plots and RViz.

std_msgs/Header header
# The round whose bearings were just published (0 before the first).
uint32 round
# Every simulated UAV, ascending.
uint16[] uav_ids
# True positions in the formation frame, same order as uav_ids, m.
geometry_msgs/Point[] true_positions
# Largest |rho - rho*| over the ring UAVs, m.
float64 max_radial_error
# Largest |wrap(theta - theta*)| over the ring UAVs, rad.
float64 max_angular_error
# RMS of |p - slot| over every UAV, m.
float64 rms_position_error
# Largest |p - slot|, m.
float64 max_position_error
