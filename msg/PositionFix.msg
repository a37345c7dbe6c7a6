# A passive (bearing-only) position fix of one UAV.

uint8 STATUS_OK=0
uint8 STATUS_INSUFFICIENT=1
uint8 STATUS_DEGENERATE=2
uint8 STATUS_NOT_CONVERGED=3
uint8 STATUS_INVALID_INPUT=4
uint8 STATUS_AMBIGUOUS=5

std_msgs/Header header
# Number of the UAV that fixed itself.
uint16 uav_id
# Round of the bearings used.
uint32 round
# One of the STATUS_ constants; position and covariance are meaningful only for STATUS_OK.
uint8 status
# Position, formation frame, m (z = 0).
geometry_msgs/Point position
# Heading, rad, formation frame (NaN when only unsigned angles were used).
float64 heading
# Row-major 2x2 position covariance, m^2.
float64[4] covariance
# RMS of the angular residuals, rad.
float64 residual_rms
# Geometric dilution of precision: sqrt(trace(covariance)) per rad of bearing noise, m/rad.
float64 gdop
# Transmitters used (identified ones included).
uint16[] transmitter_ids
# Human-readable reason when status is not STATUS_OK.
string message
