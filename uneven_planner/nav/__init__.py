"""Navigation logic the ROS shell needs but that needs no rclpy: local map, tracking, goals."""
