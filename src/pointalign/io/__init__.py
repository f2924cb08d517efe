"""Reading and writing files. By role: ``clouds/`` (one reader per cloud format, the format table, the
chunked readers), ``pairs/`` (correspondence files), ``trajectories/``, ``writers/`` (atomic outputs,
residuals, JUnit, chunked clouds, geodetic transforms); here, what several roles share: opening files
(``files``, ``stdio``), delimited tables and columns, ``.npy``, transforms, manifests and images.

io imports core and errors, never pipeline, cli or report.
"""
