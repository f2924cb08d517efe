"""One module per command: its click options and its call into the pipeline (lazy_group.py imports each
when it is asked for)."""
