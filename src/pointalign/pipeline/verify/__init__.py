"""The verdict on a registered pose: independent signals (overlap both ways, residual sharpness, normals,
the basin, a unique optimum, free space, the consensus's significance), each with its threshold.

Entry: ``verification.verify``. May import core, io and the pipeline's shared modules; no other use case
(every use case that registers clouds asks it).
"""
