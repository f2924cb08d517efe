"""One pair of a ``register`` run made into an edge: the screen, the pair registration on per-scan features, the edge
ICP and its information matrix."""
