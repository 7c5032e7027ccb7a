"""JUnit XML reports for CAM pipelines: a testsuite per file, a testcase per check.

Built from the report objects of :mod:`orthopost.outputs.report` (the same
data as the JSON report), so every format says the same thing.  A check that
does not apply to a run is a ``<skipped>`` test case; errors of a check are a
``<failure>`` whose text lists each diagnostic at its ``file:line:column``;
bad input (``invalid`` verdict) is an ``<error>`` on the ``gcode`` test case.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

__all__ = ["junit_bytes"]

_INPUT_CHECKS = ("input", "machine", "gcode")


def _line(d: dict) -> str:
    loc = d["file"] or "<input>"
    if d["line"] is not None:
        loc += f":{d['line']}" + (f":{d['column']}" if d["column"] is not None else "")
    return f"{loc}: {d['severity']} {d['code']}: {d['message']}"


def _cases(f: dict):
    """(name, applicable, diagnostics) for every test case of one file, in a fixed order."""
    by_check: dict[str, list] = {}
    for d in f["diagnostics"]:
        by_check.setdefault(d["check"], []).append(d)
    names = ["gcode"] + [c["name"] for c in f["checks"]]
    extra = sorted(set(by_check) - set(names) - {"input"})
    applicable = {c["name"]: c["applicable"] for c in f["checks"]}
    yield "gcode", True, by_check.get("input", []) + by_check.get("gcode", [])
    for n in names[1:] + extra:
        yield n, applicable.get(n, True), by_check.get(n, [])


def junit_bytes(files: list[dict]) -> bytes:
    """Serialize file reports (``report.file_report`` objects) as JUnit XML."""
    root = ET.Element("testsuites", name="orthopost")
    totals = {"tests": 0, "failures": 0, "errors": 0, "skipped": 0}
    for f in files:
        suite = ET.SubElement(root, "testsuite", name=f["file"])
        counts = {"tests": 0, "failures": 0, "errors": 0, "skipped": 0}
        for name, applicable, diags in _cases(f):
            case = ET.SubElement(suite, "testcase", classname=f"orthopost.{name}", name=name,
                                 file=f["file"])
            counts["tests"] += 1
            errs = [d for d in diags if d["severity"] == "error"]
            if not applicable:
                ET.SubElement(case, "skipped", message="not applicable to this run")
                counts["skipped"] += 1
            elif errs:
                bad_input = name in _INPUT_CHECKS
                tag = "error" if bad_input else "failure"
                el = ET.SubElement(case, tag, type=errs[0]["code"],
                                   message=f"{len(errs)} error(s), first at line {errs[0]['line']}: "
                                           f"{errs[0]['message']}")
                el.text = "\n".join(_line(d) for d in diags) + "\n"
                counts["errors" if bad_input else "failures"] += 1
            elif diags:
                out = ET.SubElement(case, "system-out")
                out.text = "\n".join(_line(d) for d in diags) + "\n"
        for k, v in counts.items():
            suite.set(k, str(v))
            totals[k] += v
    for k, v in totals.items():
        root.set(k, str(v))
    ET.indent(root)
    return ET.tostring(root, encoding="utf-8", xml_declaration=True) + b"\n"
