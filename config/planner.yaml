# planner_node: receding-horizon planner on uneven terrain. Every parameter has a default, so
# the node also runs with no arguments. Under "/**" the file applies in any namespace (Clearpath
# runs nodes under /a200_xxxx) and to any node name; keys that are no parameter of planner_node
# are reported in its log at start-up.
# Run: planner_node --ros-args --params-file config/planner.yaml [-p NAME:=VALUE ...]
# With the simulator (or a bag played with --clock) add -p use_sim_time:=true.
# Parameters marked * in `planner_node --help` change on a running node
# (ros2 param set /planner_node NAME VALUE); the others are read-only after start-up.
# Doubles must be written as doubles (7.0, not 7): ROS 2 parameters are strictly typed.
/**:
  ros__parameters:
    # --- lifecycle -----------------------------------------------------------------------
    autostart: true                 # configure + activate at start; false: wait for a manager

    # --- frames and topics ---------------------------------------------------------------
    odom_frame_id: odom             # world frame: plan, markers and the map are in it
    base_frame_id: base_link        # robot frame; goals in it are relative to the robot
    lidar_frame_id: lidar_link      # clouds in this frame are mapped by lidar_xyz / lidar_rpy
    lidar_xyz: [0.0, 0.0, 0.495]    # LiDAR origin in base_link, m (tf2 is used where present)
    lidar_rpy: [0.0, 0.0, 0.0]      # LiDAR orientation in base_link, rad, R = Rz Ry Rx
    twist_stamped: false            # true: cmd_vel is geometry_msgs/TwistStamped
    control_rate_hz: 25.0           # cmd_vel rate while a goal is active, steady clock (>= 20)
    replan_period_s: 0.5            # ROS-time s between cycles (each re-plans); 0.4: >2/s
    max_check_age_s: 0.0            # s, command only while the last check is this fresh (0: 2 x period)
    map_update_rate_hz: 10.0        # newest cloud into the map this often; older ones dropped
    cloud_pose_max_gap_s: 0.1       # a sensor-frame cloud needs odometry this close in time
    max_cloud_points: 500000        # larger clouds are dropped
    publish_markers: true           # ~/markers (while subscribed): patch by height, contacts
    marker_spacing: 0.25            # grid step of the patch marker, m
    diagnostics_period_s: 1.0       # diagnostics period (plus one per replan / status change)
    jax_cache_dir: ''               # programs + compiled code: '' = ~/.cache/uneven_planner/jax
    odom_2d: auto                   # 2-D odometry (z, roll, pitch 0): auto-detect | true | false
    imu_rpy: [0.0, 0.0, 0.0]        # IMU (topic imu) orientation in base_link, rad
    imu_timeout_s: 0.5              # older IMU samples unused: roll/pitch from the terrain model
    imu_gravity_time_constant_s: 1.0  # raw IMU: the attitude filter follows the accelerometer, s
    use_localizer: false            # true: map -> odom from localization (nav_msgs/Odometry
                                    # in map_frame_id) where tf2 has none; map goals held fixed
    map_frame_id: map               # fixed frame of the localiser and of goals held in it
    localizer_window_s: 2.0         # s, map -> odom averaged over the localiser poses this old
    localizer_timeout_s: 2.0        # s without a localiser pose: 'stale' (last map -> odom kept)

    # --- terrain patch and rolling map ---------------------------------------------------
    patch_radius: 7.0               # m, terrain fitted over this disc around the robot (paper)
    num_frequencies: 50             # Fourier frequencies N (paper: 100; 50 under terrain_model
                                    # residual's spline, chosen by held-out error)
    patch_margin: 0.6               # m, planning region inside patch_radius - margin
    region_half_width: 2.0          # m, half width of the region across the travel
    map_cell_size: 0.1              # m, rolling height map cells
    map_keep_radius: 12.0           # m, cells farther from the robot are forgotten
    map_reduce: mean                # mean | max height of a scan's points in a cell
    footprint_points: true          # the ground under the wheels (from odom) goes in the map
    coverage_cell: 0.5              # m, coarse cells on which coverage is measured
    min_patch_coverage: 0.25        # observed fraction of the patch needed to plan
    goal_check_radius: 1.0          # m, disc around a local goal that must be observed ...
    min_goal_coverage: 0.3          # ... to at least this fraction
    min_progress: 0.25              # m, a local goal must be this much nearer the goal
    route: true                     # local goals and progress by a route over the map (round
                                    # hazards beyond the patch); false: the straight line
    route_half_size: 12.0           # m, half edge of the map window the route covers

    # --- safety --------------------------------------------------------------------------
    odom_timeout_s: 0.5             # older odometry: stop ('stale_odom')
    cloud_timeout_s: 2.0            # no cloud stamped within this: stop ('no_cloud')
    goal_tolerance: 0.3             # m, goal reached ('reached')
    yaw_tolerance: 0.25             # rad, a goal's heading met within (turning in place where
                                    # the ground allows; reached in position if not); 3.1416: off
    min_tipover_deg: 10.0           # smallest accepted tip-over margin ahead and at goals
    max_residual_m: 0.08            # largest accepted four-wheel residual ahead ('unsafe')
    safety_horizon_s: 10.0          # s of each plan that are checked (all of a final plan)
    max_attitude_deg: 30.0          # largest predicted roll / pitch ahead ('unsafe')
    min_body_clearance_m: 0.05      # m, the chassis underside above the ground along a plan
    max_misfit_m: 0.15              # m, largest terrain-model misfit to observed ground
                                    # around a plan or a goal ('unsafe', 'goal_unsafe')
    hidden_drop_check: true         # refuse plans onto hidden drops ('unsafe'): ground in the
                                    # LiDAR's view never hit, beside ground below the model
    view_cell: 0.2                  # m, cells of the grid recording the LiDAR's view
    view_min_range: 2.6             # m, ground nearer than this is in the blind disc
    view_max_range: 4.5             # m, ground farther than this is not counted as in view
    view_sweep: 1.0                 # m, range change in view after which an empty cell is
                                    # hidden (the rings have crossed it)
    start_lane_half_width: 0.0      # m, never-seen ground round the start carries the body
                                    # only this close to the line ahead of the start (0: off;
                                    # 0.45 where the start faces a clear, drivable way)
    hidden_drop_m: 0.2              # m, hidden cells are a drop where observed ground within
    hidden_drop_radius: 1.5         # this many m lies hidden_drop_m below the terrain model,
                                    # or the ground beyond them that far below the ground before
    hidden_drop_clearance: 0.4      # m, footprints keep this much beyond their reach from a drop

    # --- re-planning ---------------------------------------------------------------------
    replan_lead_s: 0.3              # s, least lead: a new plan takes over this long after its
                                    # cycle began (more: the median of recent replan latencies)
    nominal_speed: 0.8              # m/s, plan horizons sized for it (0: fixed 19.8 s)
    nominal_accel: 0.4              # m/s^2, ramps of that sizing
    min_horizon_s: 2.0              # s, shortest plan horizon
    max_tracking_error: 0.25        # m, farther from the reference: plan from odometry
    observed_horizon_s: 2.0         # s of a plan over which no wheel is on hidden ground
    brake_decel: 1.0                # m/s^2, ordinary stops brake at this rate (plans checked under it)
    refit_distance: 0.5             # m, re-use the fit this close when no cloud came
    accel_time_constant_s: 0.3      # s, low-pass of the odometry acceleration estimate
    max_start_accel: 1.0            # m/s^2, clip of that estimate

    # --- no dead ends --------------------------------------------------------------------
    stuck_time_s: 20.0              # s without progress: recover, then end the goal
    stuck_progress_m: 0.3           # m, what counts as progress
    recoveries: 1                   # back-offs before the goal ends ('stuck', ...)
    recovery_distance: 1.0          # m, how far a back-off reverses

    # --- trajectory tracking (cmd_vel) ---------------------------------------------------
    tracking:
      v_max: 1.0                    # m/s
      omega_max: 1.5                # rad/s
      a_max: 1.0                    # m/s^2
      alpha_max: 3.0                # rad/s^2
      k_x: 1.0                      # along-track gain, 1/s
      k_y: 4.0                      # cross-track gain, 1/m^2
      k_yaw: 4.0                    # heading gain (times speed), 1/m
      k_heading: 1.0                # speed-independent heading gain, 1/s
      k_approach: 1.5               # turn gain towards the end point after the plan, 1/s
      approach_speed: 0.3           # m/s after the plan's time has run out
      max_dt: 0.5                   # s, time-step cap of the rate limits

    # --- vehicle (Clearpath Husky of pybullet_data/husky/husky.urdf) ----------------------
    vehicle:
      half_length: 0.256            # m, wheel centres at x = +-half_length
      half_width: 0.2854            # m, wheel centres at y = +-half_width
      wheel_radius: 0.17775         # m
      wheel_center_z: 0.03282       # m, wheel centres above base_link
      base_link_height: 0.14493     # m, base_link above the contact plane at rest
      mass: 44.0                    # kg
      com: [-0.067, 0.0, 0.08307]   # m, centre of mass in base_link
      chassis_half_length: 0.5037   # m, the chassis underside spans x = +-this
      chassis_half_width: 0.28545   # m, and y = +-this (husky.urdf's collision box)
      chassis_floor: 0.00877        # m, the underside below base_link (0.136 m above ground)

    # --- trajectory optimiser (uneven_planner.core.planner.PlannerConfig; these mirror its
    # defaults, which test_planner_node checks) --------------------------------------------
    method: gd                      # gd (projected gradient descent, the paper's) | cem
    iterations: 20                  # gd: most outer iterations
    replan_iterations: 4            # gd: most outer iterations of a warm-started re-plan
    learning_rate: 0.4              # gd: initial Adam step, m of control-point motion
    momentum: 0.9                   # gd: Adam b1
    batch: 100                      # cem: samples per iteration (paper: 100 and 20)
    elite_fraction: 0.1             # cem: elite share
    cem_iterations: 30              # cem: iterations
    cem_init_std: 2.0               # cem: initial sigma, m
    seed: 0                         # cem: PRNG seed
    w_theta: 0.2                    # evens out the four tip-over margins (paper: 0.05, 0.2)
    epsilon: 0.6283185307179586     # rad (36 deg), margin below which the stability cost rises
    w_stability: 20.0               # stability cost weight against the kinematic cost
    w_acc: 1.0                      # acceleration term of the kinematic cost
    w_curv: 1.0                     # squared-curvature term of the kinematic cost
    use_stability: true             # false: kinematic cost only (the --no-stability baseline)
    pose_model: wheel3              # paper | reduced | wheel | wheel3
    warm_iterations: 2              # gd: Gauss-Newton iterations from the previous poses
    detours: [-3.0, -1.5, 1.5, 3.0] # gd: lateral offsets (m) of the candidate starts
    starts: 1                       # gd: candidates that descend side by side
    num_steps: 100                  # trajectory samples K (paper: 100)
    dt: 0.2                         # s between samples (paper: 0.2): a 19.8 s horizon
    order: 10                       # polynomial degree per axis (paper: 10)
    rtol: 0.001                     # gd: relative cost change of the stopping rule
    xtol: 0.02                      # gd: coefficient step of the stopping rule, m
    float32_grid: true              # tabulate the fitted terrain in float32 for the pose solver
    max_speed: 1.0                  # m/s, the base's top speed (plan limit)
    max_accel: 1.0                  # m/s^2, largest planned change of speed
    max_yaw_rate: 1.0               # rad/s, largest planned yaw rate (skid steer)
    w_limits: 100.0                 # weight of the limit cost (0: the paper's objective)
    w_clearance: 200.0              # 1/m, weight of the body-clearance cost (0: the paper's)
    clearance_margin: 0.08          # m, underside height above the ground where it acts
    terrain_model: residual         # residual (Fourier + 0.1 m residual spline) | fourier (paper)
