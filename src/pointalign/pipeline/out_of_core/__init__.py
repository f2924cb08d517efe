"""Two clouds larger than memory: read in chunks and voxelised while read (``grid``), registered by the
clouds' use case on the kept points, every source point's residual measured chunk by chunk, the moved cloud
written chunk by chunk (``write``).

Entry: ``registration.align_out_of_core``. May import core, io, the shared modules, ``clouds`` and ``pairs``
(the pairing rule); never ``align``.
"""
