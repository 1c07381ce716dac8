"""Training of the generator: motion VAE, style encoder, physics-aware latent diffusion (+ ablations)."""
