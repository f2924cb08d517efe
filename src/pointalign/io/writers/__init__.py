"""What the commands write: every output staged and renamed atomically (``atomic``), residual files, JUnit
XML, clouds written a chunk at a time, and transforms for PROJ and PDAL (``geodetic``).
"""
