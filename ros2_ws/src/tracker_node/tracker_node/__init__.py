"""Reference-preview whole-body tracking for the G1: observation, policy network, checkpoint contract."""
