# planner_node on a real Clearpath Husky A200 (ROS 2 Jazzy, Clearpath's stock stack), loaded
# after planner.yaml, whose other values stay:
#   planner_node --ros-args -r __ns:=/a200_0000 \
#     --params-file config/planner.yaml --params-file config/husky_a200.yaml \
#     -r odom:=platform/odom/filtered -r points:=sensors/lidar3d_0/points \
#     -r imu:=sensors/imu_0/data
# (its 2-D odometry gets roll and pitch from the IMU: odom_2d auto, docs/ros_real_husky_rviz.md)
# Geometry and limits of Clearpath's a200 controller (wheel radius 0.1651 m, wheel separation
# 0.555 m, angular velocity and acceleration limits 1.0 rad/s and 1.0 rad/s^2), not the PyBullet
# URDF's (0.17775 m wheels, 0.5708 m track) that planner.yaml and the simulator use.
/**:
  ros__parameters:
    twist_stamped: true             # Clearpath Jazzy's platform/cmd_vel is TwistStamped
    lidar_frame_id: lidar3d_0_laser # the cloud's frame (check header.frame_id); tf2 maps it
    tracking:
      v_max: 1.0                    # m/s, the a200's top speed
      omega_max: 1.0                # rad/s, the a200 controller's angular velocity limit
      alpha_max: 1.0                # rad/s^2, its angular acceleration limit
    vehicle:
      half_length: 0.256            # m, half the 0.512 m wheelbase
      half_width: 0.2775            # m, half the 0.555 m wheel separation
      wheel_radius: 0.1651          # m
      wheel_center_z: 0.03282       # m, wheel axles above base_link
      base_link_height: 0.13228     # m, base_link above the ground (0.1651 - 0.03282)
      mass: 50.0                    # kg, the bare a200 (add the payload)
      com: [-0.067, 0.0, 0.08307]   # m, centre of mass in base_link (the URDF's; measure it
                                    # with a payload)
