"""Registration of clouds without pairs: neighbours, normals and FPFH, ICP, phase correlation, verification signals."""
