"""Readers and writers of the point-cloud formats: PLY, PCD, meshes (through trimesh), PTS, text tables and .npy, and
the ascii number rows they share."""
