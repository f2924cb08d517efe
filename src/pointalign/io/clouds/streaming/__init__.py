"""Clouds read in chunks, for files larger than memory: the stream chooser (``open_stream``), LAS/LAZ chunks,
memory-mapped binary PLY/PCD chunks, and the types they share."""
