"""Matched pairs: the pairing rule of two point files (id, index, or a registration), the closed form or
RANSAC on the pairs, the surveyor's adjustment (uncertainty, global test, data snooping) and its document
blocks, the worst points.

Entry: ``align_pairs.align_pairs``. May import core, io and the pipeline's shared modules; no other use case.
"""
