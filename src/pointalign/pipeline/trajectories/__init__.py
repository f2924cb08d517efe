"""Trajectories (TUM, KITTI, EuRoC): associated by timestamp as evo does, aligned with any model, evo's APE
and RPE, gates; their batch rows and their ``info``.

Entry: ``evaluation.align_trajectories``. May import core, io and the shared modules; no other use case.
"""
