"""Two clouds without correspondences: global registration on FPFH matches (or ICP alone), the challenger
search, coarse-to-fine ICP, voxels, the fine target, the residual pass, clouds held narrow, moving a cloud.

Entry: ``align_clouds.align_clouds``. May import core, io, the pipeline's shared modules (options, gates,
result, alignment) and ``verify``; never ``align`` (the dispatcher) nor another use case above it.
"""
