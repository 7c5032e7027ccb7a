"""SARIF 2.1.0 reports: every diagnostic as a result at its G-code line and column.

Built from the report objects of :mod:`orthopost.outputs.report`.  The rules
are the whole diagnostic code table (so rule indices are stable across runs);
numeric findings carry their measured value, limit and unit in ``properties``.
"""

from __future__ import annotations

import json
from pathlib import PurePath

from .._version import __version__
from ..diagnostics import CODES

__all__ = ["sarif_dict", "sarif_bytes"]

_LEVEL = {"error": "error", "warning": "warning", "info": "note"}
_RULE_INDEX = {code: i for i, code in enumerate(CODES)}


def _uri(path: str) -> str:
    p = PurePath(path)
    return p.as_uri() if p.is_absolute() else p.as_posix()


def _result(d: dict) -> dict:
    res = {
        "ruleId": d["code"],
        "ruleIndex": _RULE_INDEX[d["code"]],
        "level": _LEVEL[d["severity"]],
        "message": {"text": d["message"]},
    }
    if d["file"]:
        phys = {"artifactLocation": {"uri": _uri(d["file"])}}
        if d["line"] is not None:
            region = {"startLine": d["line"]}
            if d["column"] is not None:
                region["startColumn"] = d["column"]
            if d["text"]:
                region["snippet"] = {"text": d["text"]}
            phys["region"] = region
        res["locations"] = [{"physicalLocation": phys}]
    props = {k: d[k] for k in ("check", "value", "limit", "unit", "time", "first_sample",
                               "worst_sample", "last_sample", "key") if d[k] is not None}
    if props:
        res["properties"] = props
    return res


def sarif_dict(files: list[dict]) -> dict:
    rules = [{"id": c.code, "name": c.check, "shortDescription": {"text": c.title},
              "defaultConfiguration": {"level": _LEVEL[str(c.severity)]}}
             for c in CODES.values()]
    artifacts = [{"location": {"uri": _uri(f["file"])},
                  **({"hashes": {"sha-256": f["sha256"]}} if f["sha256"] else {})} for f in files]
    return {
        "$schema": "https://json.schemastore.org/sarif-2.1.0.json",
        "version": "2.1.0",
        "runs": [{
            "tool": {"driver": {"name": "orthopost", "version": __version__,
                                "informationUri": "https://orthopost.invalid/docs/diagnostics.md",
                                "rules": rules}},
            "artifacts": artifacts,
            "results": [_result(d) for f in files for d in f["diagnostics"]],
        }],
    }


def sarif_bytes(files: list[dict]) -> bytes:
    return (json.dumps(sarif_dict(files), indent=2, ensure_ascii=False) + "\n").encode("utf-8")
