"""The shapes of point sets: the transform type, rotations, moments, voxel grids, extents and spacing."""
