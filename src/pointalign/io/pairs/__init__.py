"""Correspondence files: one row per matched pair (``correspondences``), and the fast paths of the big
ones (a CSV's columns straight from polars, a ``.npy`` in blocks).
"""
