"""Point clouds on disk: the ``Cloud`` value (``cloud``), the format table that picks a reader and a writer
by extension (``formats``), the viewpoints a scan declares (``viewpoints``); the readers and writers in
``point_formats`` (PLY, PCD, meshes, PTS, text) and ``survey_formats`` (LAS/LAZ/COPC, E57), and the chunked
readers for clouds larger than memory in ``streaming`` (``open_stream`` chooses, ``stream_types`` is what they
share).

A new format: one module in ``point_formats`` or ``survey_formats`` that validates its header against the file's
size, and one row in ``formats``.
"""
