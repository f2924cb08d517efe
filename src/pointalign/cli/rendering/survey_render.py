"""The surveyor's summary on stderr: sigma0, the global test, parameter standard deviations, removed
blunders and the worst points (from the document's ``uncertainty`` and ``helmert`` blocks)."""

from __future__ import annotations

from typing import Any

from rich.markup import escape
from rich.table import Table

from .console import print_renderables

_WORST_SHOWN = 10  # points listed without -v
# Helmert's seven parameters are a datum shift's: rotations of seconds of arc. Beyond a degree the small-angle
# parameters describe no rotation a geodesist would write down, so the line is left out (the document keeps it).
HELMERT_MAX_DEG = 1.0


def _n(value: float | None, digits: int = 4) -> str:
    return "–" if value is None else f"{value:.{digits}g}"


def _familywise(snooping: dict[str, Any]) -> str:
    rate = snooping.get("familywise_alpha")
    return "null" if rate is None else f"{100 * rate:.2g} %"


def print_survey(document: dict[str, Any], verbose: int = 0) -> None:
    u = document["uncertainty"]
    table = Table(title="uncertainty (Gauss-Markov)", show_header=False, title_justify="left", box=None, padding=(0, 2))
    table.add_column(style="bold cyan", no_wrap=True)
    table.add_column()
    line = f"{_n(u['sigma0'])} (redundancy {u['redundancy']} = {u['observations']} observations - {u['unknowns']})"
    if u["sigma_apriori"] is not None:
        line += f", a-priori {_n(u['sigma_apriori'])}"
    table.add_row("sigma0", line)
    test = u["global_test"]
    if test is not None:
        verdict = "[green]passed[/]" if test["passed"] else "[bold red]REJECTED[/]"
        table.add_row(
            "global test",
            f"chi2 {test['statistic']:.4g} vs {test['critical']:.4g} (dof {test['dof']}, alpha {test['alpha']}), "
            f"variance factor {test['variance_factor']:.4g}: {verdict}",
        )
    if u["std"] is not None:
        table.add_row("std", "  ".join(f"{k} {_n(v)}" for k, v in u["std"].items()) + "  (rotation in radians)")
    helmert = document.get("helmert")
    small = document["transform"]["rotation_angle_deg"] <= HELMERT_MAX_DEG
    if small and helmert is not None and helmert.get(helmert["convention"], {}).get("std") is not None:
        entry = helmert[helmert["convention"]]
        p, s = entry["parameters"], entry["std"]

        def pm(k: str, digits: str) -> str:
            return f"{k} {p[k]:{digits}}" + (f"±{s[k]:.2g}" if s[k] is not None else " (fixed)")

        table.add_row(
            f"helmert ({helmert['convention']})",
            "  ".join(pm(k, ".6f") for k in ("rx", "ry", "rz")) + " arcsec  " + pm("s", ".4f") + " ppm",
        )
    snooping = u["snooping"]
    if snooping is not None:
        removed = snooping["removed"]
        names = ", ".join(
            f"{escape(r['id']) if r['id'] is not None else r['index']} (w {r['w']:.3g}, r {_n(r['redundancy'], 2)})"
            for r in removed
        )
        table.add_row(
            "snooping",
            f"{snooping['statistic']}-test, alpha0 {snooping['alpha0']} per test (familywise "
            f"{_familywise(snooping)} over {snooping.get('tests', 0)} tests), critical {_n(snooping['critical'])}: "
            + (f"removed {len(removed)}: {names}" if removed else "no point removed"),
        )
    print_renderables(table)  # the block's warnings are the result's, printed with the summary above
    points = u["points"] if verbose else u["points"][:_WORST_SHOWN]
    if not points:
        return
    d = document["dimension"]
    distances = ("horiz", "vert") if d == 3 else ("dist",)  # a 2-D fit has no vertical
    names = ("point", *(f"d{a}" for a in "xyz"[:d]), *distances, "w", "r", "flags")
    table_rows = []
    for p in points:
        label = escape(p["id"]) if p["id"] is not None else str(p["index"])
        cells = [label, *(f"{p[f'd{a}']:.4g}" for a in "xyz"[:d]), f"{p['horizontal']:.4g}"]
        cells += [_n(p["vertical"])] if d == 3 else []
        cells += [_n(p["w"], 3), _n(p["redundancy"], 2), ", ".join(p["flags"])]
        table_rows.append(cells)
    rows = Table(
        title="points, worst first ("
        + ("horiz/vert: residual components" if d == 3 else "dist: the residual")
        + ", w: w-test, r: redundancy)",
        title_justify="left",
        box=None,
        padding=(0, 1),
        collapse_padding=True,
    )
    for i, name in enumerate(names):
        numeric = name not in ("point", "flags")
        # a number is never cut: its column is as wide as its widest cell; only the flags' words wrap
        widest = max([len(name), *(len(r[i]) for r in table_rows)]) if numeric or name == "point" else None
        rows.add_column(name, justify="right" if numeric else "left", min_width=widest, no_wrap=widest is not None)
    for cells in table_rows:
        rows.add_row(*cells)
    print_renderables(rows)
    if not verbose and len(u["points"]) > _WORST_SHOWN:
        more = len(u["points"]) - _WORST_SHOWN
        print_renderables(f"  ... {more} more (-v lists all; --residuals-out writes every pair)")
