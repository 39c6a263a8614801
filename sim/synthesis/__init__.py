"""Risk synthesis: scene preparation, target estimation, quintic trajectories in the Frenet frame, the batched JAX kernel."""
