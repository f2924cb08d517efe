"""The coordinate reference system a LAS/LAZ/COPC file declares, without pyproj: the OGC WKT record's name and its
top-level EPSG code, or the GeoTIFF keys' EPSG codes (LAS 1.4 R15, section 2.5); E57's ``coordinateMetadata``.

The result is a small dict for the result document's ``inputs[].crs`` and for ``info``:
``{"name": ..., "epsg": 32633 or None, "source": "wkt" | "geotiff"}``."""

from __future__ import annotations

import re
from collections.abc import Iterable
from typing import Any

_EPSG = re.compile(r'(?:AUTHORITY|ID)\[\s*"EPSG"\s*,\s*"?(\d+)"?', re.IGNORECASE)
_PROJECTED_KEY, _GEOGRAPHIC_KEY, _VERTICAL_KEY = 3072, 2048, 4096
_USER_DEFINED = 32767


def _top_level_epsg(wkt: str) -> int | None:
    """The EPSG code of the whole CRS: the authority at bracket depth 1 (the inner ones name its datum, units...)."""
    for match in _EPSG.finditer(wkt):
        before = wkt[: match.start()]
        if before.count("[") - before.count("]") == 1:
            return int(match.group(1))
    return None


def _wkt_crs(wkt: str) -> dict[str, Any]:
    name = wkt.split('"')[1] if wkt.count('"') >= 2 else wkt[:60]
    return {"name": name, "epsg": _top_level_epsg(wkt), "source": "wkt"}


def _geotiff_crs(record: Any) -> dict[str, Any]:
    codes = {int(k.id): int(k.value_offset) for k in getattr(record, "geo_keys", []) if k.tiff_tag_location == 0}
    horizontal = codes.get(_PROJECTED_KEY) or codes.get(_GEOGRAPHIC_KEY)
    epsg = horizontal if horizontal and 1024 <= horizontal < _USER_DEFINED else None
    vertical = codes.get(_VERTICAL_KEY)
    name = f"EPSG:{epsg}" if epsg else "GeoTIFF keys"
    if vertical and 1024 <= vertical < _USER_DEFINED:
        name += f" + EPSG:{vertical}"
    return {"name": name, "epsg": epsg, "source": "geotiff"}


def declared_crs(header: Any) -> dict[str, Any] | None:
    """The CRS a laspy header's VLRs and EVLRs declare, or None."""
    records = [*header.vlrs, *(header.evlrs or [])]
    projection = [v for v in records if v.user_id == "LASF_Projection"]
    wkt = next((getattr(v, "string", None) for v in projection if v.record_id in (2111, 2112)), None)
    if wkt:
        return _wkt_crs(wkt.strip("\x00"))
    keys = next((v for v in projection if v.record_id == 34735), None)
    if keys is not None:
        return _geotiff_crs(keys)
    return None


def text_crs(text: str, source: str) -> dict[str, Any] | None:
    """A CRS given as text (E57's ``coordinateMetadata``): WKT, or ``EPSG:32633``; None when empty."""
    text = text.strip()
    if not text:
        return None
    if "[" in text:
        return {**_wkt_crs(text), "source": source}
    code = re.fullmatch(r"EPSG:\s*(\d+)", text, re.IGNORECASE)
    return {"name": text, "epsg": int(code.group(1)) if code else None, "source": source}


def crs_label(crs: dict[str, Any]) -> str:
    """``EPSG:32633 (WGS 84 / UTM zone 33N)``, or the name alone when there is no code."""
    if crs.get("epsg") and not str(crs["name"]).startswith("EPSG:"):
        return f"EPSG:{crs['epsg']} ({crs['name']})"
    return str(crs["name"])


def same_crs(a: dict[str, Any], b: dict[str, Any]) -> bool | None:
    """Whether two declared CRSs are the same: by EPSG code when both have one, else by name; None: cannot tell."""
    if a.get("epsg") and b.get("epsg"):
        return bool(a["epsg"] == b["epsg"])
    if a.get("source") == b.get("source") == "wkt":
        return " ".join(str(a["name"]).lower().split()) == " ".join(str(b["name"]).lower().split())
    return None


def different_crs_warning(inputs: Iterable[Any]) -> str | None:
    """A warning when two inputs (``InputInfo``) declare different CRSs: the transform then absorbs a reprojection."""
    declared = [i for i in inputs if getattr(i, "crs", None) is not None]
    if len(declared) < 2 or same_crs(declared[0].crs, declared[1].crs) is not False:
        return None
    a, b = declared[0], declared[1]
    return (
        f"{a.path} declares {crs_label(a.crs)} and {b.path} {crs_label(b.crs)}: the inputs are in different "
        "coordinate reference systems; reproject one into the other's (PDAL filters.reprojection) first, "
        "or the transform absorbs the reprojection"
    )
