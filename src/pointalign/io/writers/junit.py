"""JUnit XML for CI systems: one test case per batch row (failure for a gate, error for a failure)."""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from typing import Any

# What XML 1.0 forbids (its Char production): C0 controls but tab, newline and return; surrogates; FFFE, FFFF.
_NOT_XML = re.compile("[^\t\n\r\u0020-\ud7ff\ue000-\ufffd\U00010000-\U0010ffff]")


def xml_text(text: object) -> str:
    """``text`` with every character XML 1.0 cannot hold written as a visible escape (``\\x1b``)."""
    return _NOT_XML.sub(lambda m: f"\\x{ord(m.group()):02x}" if ord(m.group()) < 256 else "\ufffd", str(text))


def junit_xml(records: list[dict[str, Any]], suite: str) -> bytes:
    suite = xml_text(suite)
    failures = sum(r["status"] == "gate_failed" for r in records)
    errors = sum(r["status"] == "error" for r in records)
    skipped = sum(r["status"] == "skipped" for r in records)
    total_time = sum(float((r["result"].get("timing_s") or {}).get("total", 0.0)) for r in records)
    counts = {
        "tests": str(len(records)),
        "failures": str(failures),
        "errors": str(errors),
        "skipped": str(skipped),
        "time": f"{total_time:.3f}",
    }
    root = ET.Element("testsuites", {"name": "pointalign batch", **counts})
    testsuite = ET.SubElement(root, "testsuite", {"name": suite, **counts})
    for record in records:
        document = record["result"]
        case = ET.SubElement(
            testsuite,
            "testcase",
            {
                "classname": f"pointalign.batch.{suite}",
                "name": xml_text(record["name"]),
                "time": f"{float((document.get('timing_s') or {}).get('total', 0.0)):.3f}",
            },
        )
        if record["status"] == "gate_failed":
            failed = [g for g in document.get("gates", []) if not g["passed"]]
            message = "; ".join(f"{g['name']} {g['value']:.6g} (limit {g['limit']:.6g})" for g in failed)
            message = xml_text(message)
            element = ET.SubElement(case, "failure", {"type": "gate_failed", "message": message})
            element.text = message
        elif record["status"] == "error":
            error = document.get("error", {})
            message = xml_text(error.get("message", ""))
            element = ET.SubElement(case, "error", {"type": xml_text(error.get("kind", "error")), "message": message})
            element.text = message
        elif record["status"] == "skipped":
            ET.SubElement(case, "skipped", {"message": "outputs exist (--skip-existing)"})
        residuals = document.get("residuals") or {}
        if residuals:
            ET.SubElement(case, "system-out").text = (
                f"rmse={residuals.get('rmse')} p95={residuals.get('p95')} "
                f"inlier_ratio={(document.get('inliers') or {}).get('ratio')}"
            )
    ET.indent(root)
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="utf-8") + b"\n"
