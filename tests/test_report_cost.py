"""A report costs what it draws (issue #24: --report on two 1M-point clouds added 30 s colouring every residual
while the views draw a strided sample), and says so as a stage of its own."""

from __future__ import annotations

import numpy as np

from pointalign.progress import listening
from pointalign.report import page as page_module
from pointalign.report.charts import MAX_POINTS


def _document() -> dict:
    eye = np.eye(4).tolist()
    return {
        "status": "ok",
        "transform": {"matrix": eye, "inverse": eye},
        "inliers": {"threshold": 0.02},
        "pairing": "features",
        "dimension": 3,
        "residuals": {},
        "inputs": [],
    }


def test_only_the_drawn_points_are_coloured(monkeypatch):
    rng = np.random.default_rng(0)
    n = 20 * MAX_POINTS
    source = rng.normal(size=(n, 3))
    residuals = np.abs(rng.normal(size=n)) * 0.01
    sizes: list[int] = []
    real = page_module.viridis

    def counted(fraction):  # type: ignore[no-untyped-def]
        sizes.append(len(fraction))
        return real(fraction)

    monkeypatch.setattr(page_module, "viridis", counted)
    stages: list[str] = []
    with listening(lambda stage, detail: stages.append(stage)):
        html = page_module.result_report(_document(), source, source + 0.01, residuals, "big")
    assert sizes and max(sizes) <= MAX_POINTS
    assert "after · residuals" in html and stages[:1] == ["writing report"]


def test_the_batch_page_shows_status_and_message_beside_the_name():
    rows = [
        {"row": 1, "name": "good", "status": "ok", "result": {"residuals": {"rmse": 0.001}, "inliers": {}}},
        {
            "row": 2,
            "name": "broken",
            "status": "error",
            "result": {"error": {"kind": "bad_input", "message": "b.ply: no such file"}},
        },
    ]
    html = page_module.batch_report(rows, "batch")
    header = html[html.index("<tr><th>") : html.index("</tr>", html.index("<tr><th>"))]
    names = [cell.split("</th>")[0] for cell in header.split("<th>")[1:]]
    assert names[:4] == ["row", "name", "status", "message"]
    broken = html[html.index(">broken<") :]
    assert broken.index("error") < broken.index("b.ply: no such file") < broken.index("</tr>")
    assert ">null<" not in html and ">None<" not in html
