# Vehicle geometry and inertia: the Clearpath Husky of pybullet_data/husky/husky.urdf.
# Lengths in metres, mass in kg. Wheel order follows the paper: 1 front-left, 2 rear-left,
# 3 rear-right, 4 front-right.
vehicle:
  half_length: 0.256        # h: wheel centres at x = +-h (base_link frame)
  half_width: 0.2854        # w: wheel centres at y = +-w
  wheel_radius: 0.17775
  wheel_center_z: 0.03282   # wheel centres above the base_link origin
  base_link_height: 0.14493 # base_link above base_footprint (the ground plane at rest)
  mass: 44.0                # with the URDF's inertia-less links set to ~1e-3 kg
  com: [-0.067, 0.0, 0.08307]  # centre of mass in base_link (0.228 m above base_footprint)
  chassis_half_length: 0.5037  # the chassis underside (husky.urdf's collision box) spans
  chassis_half_width: 0.28545   # x = +-0.5037, y = +-0.28545 in base_link,
  chassis_floor: 0.00877        # 0.00877 below base_link (0.136 m above level ground)
