"""Phase correlation (De Castro & Morandi 1987): 2-D scans and gravity-aligned clouds on rasters (a
registration the clouds' use case calls for ``--pairing phase``), and two grey images.

Entries: ``registration.phase_registration``, ``images.align_images``. May import core, io, the shared
modules and ``clouds`` (its voxels, ICP and global registration's helpers).
"""
