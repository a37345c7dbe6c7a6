# One round of the transformed leader-follower program: who transmits, who listens to whom.

std_msgs/Header header
# Round number, increasing; never reused.
uint32 round
# Cluster this assignment is for.
uint16 cluster_id
# The round's transmitters: the centre UAV first, then ring UAVs.
uint16[] transmitter_ids
# Where each transmitter is believed to be, formation frame, m, same order as transmitter_ids.
geometry_msgs/Point[] transmitter_positions
# One plan per receiver.
ListenPlan[] plans
# Standard-deviation weights P1 (distance) and P2 (angle).
float64 distance_weight
float64 angle_weight
# Value of the program's objective (sum of eps * xi over all listen plans).
float64 objective
# Covariance of each transmitter's believed position, m^2, row-major 2x2, four
# values per transmitter in transmitter_ids order (empty: not known), so that
# receivers weight their transmitters by how well the formation knows them.
float64[] transmitter_covariances
# The targets this leader heard from the cluster's members since its previous
# assignment, in the order they arrived, each of an earlier round than this one
# (its move, target - start, was flown after that round's bearings). Pooled
# followers learn the other members' moves from here instead of each reading
# every member's target topic: one message a round for the cluster rather than
# n(n-1) deliveries in the round's burst. Anchors never appear.
EndpointTarget[] member_targets
