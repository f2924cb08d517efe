"""The report's surveyor section: sigma0, the global test, parameter standard deviations, the Helmert
parameters, removed blunders, and the table of points, worst first, with their flags."""

from __future__ import annotations

from html import escape
from typing import Any

_FLAG_STYLE = "background:#fdecea"  # rows with a flag


def _n(value: Any, digits: int = 6) -> str:
    if value is None:
        return "–"  # not "null": a reader's page, not the document
    if isinstance(value, float):
        return f"{value:.{digits}g}"
    return escape(str(value))


def survey_section(doc: dict[str, Any]) -> str:
    """HTML for the document's ``uncertainty`` (and ``helmert``) blocks; empty when there are none."""
    u = doc.get("uncertainty")
    if not u:
        return ""
    rows = [
        ("sigma0", f"{_n(u['sigma0'])} (a-priori {_n(u['sigma_apriori'])})"),
        ("redundancy", f"{u['redundancy']} = {u['observations']} observations − {u['unknowns']} unknowns"),
    ]
    test = u.get("global_test")
    if test is not None:
        verdict = "passed" if test["passed"] else "<b>REJECTED</b>"
        rows.append(
            (
                "global test (χ²)",
                f"{_n(test['statistic'])} vs {_n(test['critical'])} (dof {test['dof']}, α {test['alpha']}), "
                f"variance factor {_n(test['variance_factor'], 4)}: {verdict}",
            )
        )
    if u.get("std"):
        rows.append(("std (rotation in rad)", " · ".join(f"{escape(k)} {_n(v, 4)}" for k, v in u["std"].items())))
    helmert = doc.get("helmert")
    if helmert:
        for convention in ("position_vector", "coordinate_frame"):
            entry = helmert[convention]
            p, s = entry["parameters"], entry.get("std")
            text = " · ".join(
                f"{k} {p[k]:.6f}" + (f" ± {s[k]:.3g}" if s and s[k] is not None else "")
                for k in ("x", "y", "z", "rx", "ry", "rz", "s")
            )
            rows.append((f"Helmert, {convention.replace('_', ' ')} (m, ″, ppm)", text))
        rows.append(("PROJ", f"<code>{escape(helmert[helmert['convention']]['proj'])}</code>"))
    snooping = u.get("snooping")
    if snooping is not None:
        removed = snooping["removed"]
        labels = [escape(str(r["id"] if r["id"] is not None else r["index"])) for r in removed]
        names = ", ".join(
            f"{label} (w {r['w']:.3g}, r {_n(r['redundancy'], 2)})" for label, r in zip(labels, removed, strict=True)
        )
        rows.append(
            (
                "data snooping",
                f"{escape(snooping['statistic'])}-test, α0 {snooping['alpha0']}, "
                f"critical {_n(snooping['critical'], 4)}: "
                + (f"removed {len(removed)}: {names}" if removed else "no point removed"),
            )
        )
    for warning in u.get("warnings", []):
        rows.append(("warning", escape(warning)))
    table = "<table>" + "".join(f"<tr><th>{escape(k)}</th><td>{v}</td></tr>" for k, v in rows) + "</table>"
    d = doc.get("dimension", 3)
    distances = ["horizontal", "vertical"] if d == 3 else ["distance"]  # a 2-D fit has no vertical
    columns = ["point", *(f"d{a}" for a in "xyz"[:d]), *distances, "w", "redundancy", "MDB", "flags"]
    header = "<tr>" + "".join(f"<th>{c}</th>" for c in columns) + "</tr>"
    lines = []
    for p in u.get("points", []):
        label = p["id"] if p["id"] is not None else p["index"]
        cells = [escape(str(label)), *(_n(p[f"d{a}"], 4) for a in "xyz"[:d]), _n(p["horizontal"], 4)]
        cells += [_n(p["vertical"], 4)] if d == 3 else []
        cells += [_n(p["w"], 3), _n(p["redundancy"], 2), _n(p["mdb"], 3)]
        cells.append(escape(", ".join(p["flags"])))
        style = f' style="{_FLAG_STYLE}"' if p["flags"] else ""
        lines.append(f"<tr{style}>" + "".join(f"<td>{c}</td>" for c in cells) + "</tr>")
    listed = u.get("points_listed", len(lines))
    note = f"<p>{listed} points listed, worst first (by w, then residual).</p>"
    return (
        "<h2>Uncertainty (Gauss–Markov) and blunder tests</h2>"
        + table
        + "<h2>Points, worst first</h2>"
        + note
        + f"<div class='scroll'><table>{header}{''.join(lines)}</table></div>"  # narrow windows scroll the table
    )
