"""Motion layer: skeleton, BVH I/O, HumanML3D features, J(.) and metrics (pure Python, no rclpy)."""
