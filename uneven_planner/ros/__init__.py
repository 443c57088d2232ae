"""rclpy nodes and message conversions: the only part of the package that imports rclpy."""
