"""Unitree hg low-level messages as the robot sees them (no rclpy): packing, CRC, motor slots, a fast codec."""
