# Whom one receiver listens to in a round.

# Number of the receiving UAV.
uint16 receiver_id
# Transmitters it uses for its fix, the centre UAV included (first).
uint16[] transmitter_ids
