"""The default of every tunable setting, in one place: the library (``pointalign.align``, ``ransac``),
``AlignOptions``, ``batch`` rows and the CLI's options all read them from here, so the same job gets the same
answer whichever way it is run. Plain numbers only: ``pointalign --help`` imports this without numpy."""

from __future__ import annotations

MODEL = "rigid"
UP = "z"  # the vertical axis of the constrained models (yaw, yaw-similarity, planar)
METHOD = "svd"
PAIRING = "auto"
NAN = "error"
# survey fits: the global test, data snooping, the Helmert step's rotation convention
ALPHA = 0.05
ALPHA0 = 0.001
HELMERT_CONVENTION = "position_vector"
# RANSAC
CONFIDENCE = 0.999
MAX_ITERATIONS = 10_000_000  # an upper bound: the adaptive stop (log(1-p)/log(1-w^m)) usually ends far sooner
SEED = 0
# clouds without correspondences
MATCHING = "auto"
MATCH_RATIO = 0.9
FPFH = "numpy"
ICP_METHOD = "plane"
ICP_ITERATIONS = 200
ICP_WEIGHTING = "tukey"
