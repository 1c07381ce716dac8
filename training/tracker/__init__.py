"""Tracker training: vectorised environment on the bridge core, PPO, cluster-and-distill."""
