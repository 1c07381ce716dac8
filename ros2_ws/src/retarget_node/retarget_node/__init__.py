"""Retargeting: SMPL-22 human motion -> Unitree G1 29-DoF references (core has no rclpy import)."""
