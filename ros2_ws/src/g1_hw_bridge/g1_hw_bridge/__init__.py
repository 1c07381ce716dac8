"""The real-G1 path: Unitree hg low-level messages as the robot packs and checks them."""
