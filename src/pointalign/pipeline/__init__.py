"""Use cases in plain Python, called by the CLI and by library users alike.

At this level only what every use case shares and the commands' entry points: ``align`` (the one dispatch
of ``align``'s inputs), ``apply``, ``check``, ``info``; ``options``, ``gates``, ``result``, ``alignment`` (the
start and end of every alignment) and ``parallel``. Each sub-package is one use case; docs/architecture.md is
the map. Nothing is imported here, so importing one use case loads only what it needs.
"""
