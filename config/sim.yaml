# husky_sim_node: the PyBullet stand-in for Gazebo. Every parameter is read-only (set at start).
# Run: husky_sim_node --ros-args --params-file config/sim.yaml [-p NAME:=VALUE ...]
# Doubles must be written as doubles (240.0, not 240): ROS 2 parameters are strictly typed.
husky_sim_node:
  ros__parameters:
    terrain_file: ''                # .npz terrain; empty: the bundled default (hazard, seed 0)
    start_pose: [-5.0, 0.0, 0.0]    # [x, y, yaw] m, m, rad; the robot is settled there first
    physics_rate_hz: 240.0          # physics steps per sim second
    real_time_factor: 1.0           # requested sim s per wall s; a slow CPU runs sim time slower
    update_rate_hz: 100.0           # wall-clock loop that steps the physics in chunks
    odom_rate_hz: 50.0              # sim time (odom and sim/ground_truth)
    odom_2d: false                  # true: odom z, roll, pitch zero, as a real base's 2-D EKF
    publish_imu: true               # sensor_msgs/Imu on imu
    imu_rate_hz: 50.0               # sim time
    imu_frame_id: base_link
    imu_orientation: true           # false: no orientation (covariance[0] = -1), raw IMU
    lidar_rate_hz: 10.0             # sim time
    lidar_channels: 16
    lidar_azimuth_steps: 180        # 2 deg steps: ~30 ms of one core a scan (1800 for a VLP-16)
    lidar_min_elevation_deg: -15.0
    lidar_max_elevation_deg: 15.0
    lidar_min_range: 0.5            # m
    lidar_max_range: 20.0           # m
    lidar_frame_id: lidar_link
    lidar_xyz: [0.0, 0.0, 0.495]    # LiDAR origin in base_link, m (no TF: consumers need this)
    lidar_rpy: [0.0, 0.0, 0.0]      # LiDAR orientation in base_link, rad
    points_in_odom_frame: false     # true: points already in odom_frame_id
    publish_points_odom: true       # also the cloud in odom_frame_id on points_odom (RViz)
    cmd_timeout_s: 0.5              # sim s of cmd_vel silence before the base stops
    twist_stamped: false            # true: cmd_vel is geometry_msgs/TwistStamped
    tip_roll_limit_deg: 45.0
    tip_pitch_limit_deg: 45.0
    odom_frame_id: odom
    base_frame_id: base_link
