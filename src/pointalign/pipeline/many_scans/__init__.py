"""``register``: many scans into one frame. The scan set and its candidate pairs, the pair schedule, each
edge registered by the clouds' use case on features computed once per scan, the edge ICP and its
information matrix, the pose graph, the last refinement, the merged cloud and the document.

Entry: ``register.register_many``. May import core, io, the shared modules, ``clouds`` and ``verify``;
never ``align``.
"""
