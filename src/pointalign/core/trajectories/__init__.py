"""Trajectories: pose association and evo's error metrics."""
