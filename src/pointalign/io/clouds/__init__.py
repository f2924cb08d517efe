"""Point clouds on disk: the ``Cloud`` value (``cloud``), the format table that picks a reader and a writer
by extension (``formats``), one module per format (PLY, PCD, LAS/LAZ, E57, meshes, PTS, text), and the
chunked readers for clouds larger than memory (``streaming`` chooses, ``streaming_types`` is what they share).

A new format: one module here that validates its header against the file's size, and one row in ``formats``.
"""
