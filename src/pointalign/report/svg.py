"""The frame of an inline-SVG panel (the pose graph's): a titled, self-contained ``<svg>``. The charts with
axes, ticks and keys are in ``charts.py``."""

from __future__ import annotations

from html import escape


def _frame(width: int, height: int, body: str, title: str) -> str:
    return (
        f'<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" viewBox="0 0 {width} {height}" '
        f'role="img" aria-label="{escape(title)}"><rect width="100%" height="100%" fill="#fbfbfd"/>'
        f'<text x="8" y="16" font-size="12" fill="#333">{escape(title)}</text>{body}</svg>'
    )
