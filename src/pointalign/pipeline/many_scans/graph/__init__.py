"""The pose graph of a ``register`` run: its optimisation and pruning, the fixed scans' prior edges, and the last
refinement against the union of the others."""
