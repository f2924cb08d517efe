"""The bundled sample data (``sample_data/``), generated deterministically: control points, scans and the
multi-scan set, 2-D laser scans and images for phase correlation, trajectories. ``scripts/make_sample_data.py``
writes them; ``pointalign demo`` runs on them.
"""
