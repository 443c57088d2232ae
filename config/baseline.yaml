# baseline_node: the "usual way" for evaluation (GitHub issue 11), NOT the product's planner: a
# grid_map-style traversability costmap of the planner's rolling height map, A* and Nav2's
# regulated pure pursuit, on planner_node's topics. Every parameter has a default, so the node
# also runs with no arguments; keys that are no parameter of baseline_node are reported in its
# log at start-up. All parameters are read-only (set at start). Thresholds and why:
# docs/baseline.md.
# Run: baseline_node --ros-args --params-file config/baseline.yaml [-p NAME:=VALUE ...]
# With the simulator (or a bag played with --clock) add -p use_sim_time:=true.
# Doubles must be written as doubles (7.0, not 7): ROS 2 parameters are strictly typed.
/**:
  ros__parameters:
    # --- frames and topics (as planner_node) ---------------------------------------------
    odom_frame_id: odom             # world frame: map, plan and goals are in it
    base_frame_id: base_link        # robot frame; goals in it are relative to the robot
    lidar_frame_id: lidar_link      # clouds in this frame are mapped by lidar_xyz / lidar_rpy
    lidar_xyz: [0.0, 0.0, 0.495]    # LiDAR origin in base_link, m
    lidar_rpy: [0.0, 0.0, 0.0]      # LiDAR orientation in base_link, rad, R = Rz Ry Rx
    twist_stamped: false            # true: cmd_vel is geometry_msgs/TwistStamped
    control_rate_hz: 25.0           # cmd_vel rate while a goal is active, steady clock
    replan_period_s: 0.5            # ROS-time s between replans (2 Hz, Nav2's usual rate)
    map_update_rate_hz: 10.0        # newest cloud into the map this often; older ones dropped
    cloud_pose_max_gap_s: 0.1       # a sensor-frame cloud needs odometry this close in time
    max_cloud_points: 500000        # larger clouds are dropped
    diagnostics_period_s: 1.0       # diagnostics period (plus one per replan / status change)
    odom_2d: auto                   # 2-D odometry (z, roll, pitch 0): auto-detect | true | false
    imu_rpy: [0.0, 0.0, 0.0]        # IMU (topic imu) orientation in base_link, rad
    imu_timeout_s: 0.5              # older IMU samples unused
    imu_gravity_time_constant_s: 1.0  # raw IMU: the attitude filter follows the accelerometer, s

    # --- rolling height map (the planner's, same values as config/planner.yaml) -----------
    map_cell_size: 0.1              # m, map cells; the costmap uses the same cells
    map_keep_radius: 12.0           # m, cells farther from the robot are forgotten
    map_reduce: mean                # mean | max height of a scan's points in a cell
    footprint_points: true          # the ground under the wheels (from odom) goes in the map

    # --- costmap window and search ---------------------------------------------------------
    window_half_size: 7.0           # m, square costmap window around the robot (the planner's
                                    # 7 m patch radius): 141 x 141 cells of 0.1 m
    plan_downsample: 2              # A* on 0.2 m cells (worst of 2 x 2 map cells)
    cost_weight: 3.0                # step cost = length x (1 + cost_weight x cell cost)
    escape_radius: 0.6              # m, a robot standing on a lethal cell may leave through
                                    # lethal cells this near (footprint clearing + recovery)
    allow_unknown: false            # A* may cross unobserved cells (Nav2's default: true; here
                                    # false: on a 40 m test terrain the unobserved is off the
                                    # edge, where ridge seed 0 drove and fell) ...
    unknown_cost: 0.5               # ... at this cell cost; the path never ends in one

    # --- outcomes --------------------------------------------------------------------------
    goal_tolerance: 0.3             # m, goal reached ('reached'), as the planner
    goal_unsafe_cycles: 2           # replans in a row with the observed goal lethal: 'goal_unsafe'
    goal_check_range: 3.0           # m, ... judged only this near: farther, LiDAR noise, sparse
                                    # rings and odometry drift make single cells look lethal
                                    # (seed 0 ridge with robot-like sensing: goal_unsafe at 6.7 m)
    unreachable_time_s: 10.0        # s without a path: 'unreachable'
    stuck_time_s: 20.0              # s within stuck_progress_m of one spot: 'stuck' (Nav2's
    stuck_progress_m: 0.3           # progress checker; the planner's time and distance)
    odom_timeout_s: 0.5             # older odometry: stop ('stale_odom')
    cloud_timeout_s: 2.0            # no cloud stamped within this: stop ('no_cloud')

    # --- traversability (grid_map filters) and inflation (Nav2 inflation layer) -----------
    costmap:
      max_slope_deg: 20.0           # lethal slope: users set 20-25 for a Husky (rated more);
                                    # seed 0: 20 reached the most goals (17: slope had no path,
                                    # 15: ridge and slope had none on the true terrain)
      max_step_m: 0.10              # lethal step: below the 0.13 m clearance, ~0.56 wheel radius
      max_roughness_m: 0.05         # lethal plane-fit residual std
      weight_slope: 0.5             # cost below lethal: weighted mean of the three fractions
      weight_step: 0.3
      weight_roughness: 0.2
      plane_window: 0.5             # m, plane-fit window: about the wheel base (0.51 m)
      step_window: 0.3              # m, step window: about a wheel's contact patch
      min_known_fraction: 0.5       # observed share of a window needed for an estimate
      inscribed_radius: 0.35        # m, half the Husky's width (0.67 m): lethal around lethal
      inflation_radius: 0.7         # m, inflation cost out to here
      cost_scaling: 3.0             # 1/m, inflation cost exp(-cost_scaling (d - inscribed))

    # --- regulated pure pursuit (Nav2 RPP defaults, the planner's limits) -----------------
    pursuit:
      max_speed: 1.0                # m/s (planner max_speed)
      max_accel: 1.0                # m/s^2 (planner max_accel)
      max_yaw_rate: 1.0             # rad/s (planner max_yaw_rate)
      max_yaw_accel: 3.0            # rad/s^2 (planner tracking alpha_max)
      lookahead_time: 1.5           # s, lookahead = speed x this (RPP default) ...
      min_lookahead: 0.3            # m ... clipped to [min, max] (RPP defaults)
      max_lookahead: 0.9
      regulated_min_radius: 0.9     # m, tighter arcs slow down in proportion (RPP default)
      min_regulated_speed: 0.25     # m/s, floor of the regulation (RPP default)
      cost_speed_gain: 0.8          # speed x (1 - gain x highest cost within the lookahead)
      rotate_min_angle: 0.785       # rad, carrot farther off the heading: rotate in place
      rotate_yaw_rate: 1.0          # rad/s of rotating in place (RPP 1.8, the Husky's limit)
      approach_distance: 1.0        # m, slow down over the last stretch to the goal (RPP 0.6:
                                    # from 1 m/s the Husky stopped 0.2 m past a 0.3 m tolerance)
      min_approach_speed: 0.05      # m/s, floor of the approach
      max_dt: 0.5                   # s, time-step cap of the rate limits

    # --- vehicle (footprint put into the map; Husky of pybullet_data/husky/husky.urdf) ----
    vehicle:
      half_length: 0.256            # m, wheel centres at x = +-half_length
      half_width: 0.2854            # m, wheel centres at y = +-half_width
      wheel_radius: 0.17775         # m
      base_link_height: 0.14493     # m, base_link above the contact plane at rest
