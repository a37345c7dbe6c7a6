# CUMCM 2022 Problem B, sub-problem 1(3): the paper's Table A1.
# FY00 at the centre, FY01..FY09 on a 100 m circle, slots every 40 deg.
# Every round FY00 and at most three ring UAVs transmit; the rest adjust.
# ROS 2 parameter file: `/**` applies to every node of the package.
/**:
  ros__parameters:
    formation:
      shape: circle
      clusters: 1
      ring_size: 9
      radius_m: 100.0
      # Initial polar positions FY00..FY09 (Table A1), metres and degrees.
      initial_rho_m: [0.0, 100.0, 98.0, 112.0, 105.0, 98.0, 112.0, 105.0, 98.0, 112.0]
      initial_theta_deg: [0.0, 0.0, 40.10, 80.21, 119.75, 159.86, 199.96, 240.07, 280.17, 320.28]
    assignment:
      # K: at most this many ring UAVs transmit per round (electromagnetic silence).
      max_ring_transmitters: 3
      # Receivers with eps above this listen to three ring transmitters, others to two.
      strong_deviation_threshold: 0.5
    target:
      # The paper's correction coefficients (eq. 19): k1 = 0.5, k2 = 1.
      k1: 0.5
      k2: 1.0
      constraint_probability: 0.9
      samples: 1000
    estimator:
      # Prior on each UAV's initial position about its slot (1-sigma).
      initial_stddev_m: 10.0
      # Rounds solved exactly; older ones are folded into the prior.
      window_rounds: 64
      # A round whose bearings contradict the window is refused (0: no
      # check): by the window's RMS residual above this many bearing sigmas
      # (the estimator starts afresh), or by the round's own rise of the
      # weighted cost above its square, at least 4, per degree of freedom
      # (the round is left out; a second in a row starts afresh).
      max_residual_sigmas: 5.0
    simulation:
      rounds: 10
      bearing_noise_deg: 0.0
      seed: 0
      # cooperative (pooled estimation, the default) or paper (the paper run faithfully).
      scheme: cooperative
    # RViz output of the leader (/formation/markers, /formation/fix_poses), once per round.
    viz:
      enabled: true
      # Covariance ellipses of the fixes at this many standard deviations.
      ellipse_k_sigma: 3.0
      ellipse_points: 36
    # Trajectory nodes: optional outputs for flight stacks (see launch_notes.md).
    px4:
      # px4_msgs/TrajectorySetpoint (NED) and the OffboardControlMode heartbeat on fmu/in/...
      enabled: false
      # '' puts PX4's topics in the UAV's namespace (/fy03/fmu/in/...); '/px4_1' for PX4's own.
      namespace: ''
    pose_setpoint:
      # geometry_msgs/PoseStamped on setpoint_pose.
      enabled: false
