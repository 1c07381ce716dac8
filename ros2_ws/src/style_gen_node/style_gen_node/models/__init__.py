"""Generator networks (pure torch, no rclpy): motion VAE, style encoder, multi-condition denoiser."""
