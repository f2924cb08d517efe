"""What the commands print and write: summaries, survey and trajectory tables, progress lines, the console,
the bytes of align's outputs."""
