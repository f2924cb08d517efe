"""``batch``: a manifest of alignments, each row run on its own through ``align`` (or the trajectories'
use case), in worker processes that may die or hang without taking the batch with them.

The top floor of the pipeline: it may import ``align`` and every use case; nothing imports it.
"""
