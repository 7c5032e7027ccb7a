"""``orthopost trace info | export | plot`` through click's CliRunner."""

from __future__ import annotations

import csv
import io
import json
import struct

import numpy as np
import pytest
from click.testing import CliRunner
from mcap.reader import make_reader

from orthopost.cli import main
from orthopost.outputs.trace import DEFAULT_RATE_HZ

from .test_trace import kept_at, make_result, result, write_trace  # noqa: F401  (module fixture; JSON)


@pytest.fixture(scope="module")
def trace_file(result, tmp_path_factory):  # noqa: F811
    path = tmp_path_factory.mktemp("tools") / "t.mcap"
    write_trace(path, result)
    return path


def _run(*args):
    r = CliRunner().invoke(main, list(args), catch_exceptions=False)
    return r.exit_code, r.output


def _kept(result):  # noqa: F811
    return kept_at(result.plan.t, DEFAULT_RATE_HZ, [d.worst_sample for d in result.diagnostics])


def test_info_reports_topics_counts_time_range_and_worst_values(trace_file, result):  # noqa: F811
    code, out = _run("trace", "info", str(trace_file), "--json")
    assert code == 0
    info = json.loads(out)
    kept = _kept(result)
    assert info["topics"]["/conditioning"] == {"schema": "orthopost.Conditioning", "messages": len(kept)}
    assert info["end_s"] == pytest.approx(result.plan.t[-1], abs=1e-9)
    worst = {w["quantity"]: w for w in info["worst"]}
    # oracle: the worst kappa over the kept samples, straight from the Result's arrays
    kappa = result.joints.kappa[kept]
    i = int(np.nanargmax(kappa))
    w = worst["kappa"]
    assert w["value"] == pytest.approx(kappa[i], rel=1e-9)
    assert w["sample"] == kept[i]
    assert w["line"] == result.toolpath.line[result.samples.segment[kept[i]]]
    assert w["limit"] == result.machine.limits.kappa_max
    assert w["status"] == ("VIOLATED" if kappa[i] > result.machine.limits.kappa_max else "ok")
    psi1 = result.joints.psi[kept, 0]
    assert worst["psi (smallest)"]["value"] == pytest.approx(np.nanmin(psi1), rel=1e-9)
    code, text = _run("trace", "info", str(trace_file))
    assert code == 0 and "/conditioning" in text and "worst values:" in text
    assert f"line {w['line']}" in text


def test_export_csv_round_trips_the_messages(trace_file, result, tmp_path):  # noqa: F811
    out = tmp_path / "c.csv"
    code, _ = _run("trace", "export", str(trace_file), "--topic", "/joints", "-o", str(out))
    assert code == 0
    rows = list(csv.DictReader(io.StringIO(out.read_text())))
    kept = _kept(result)
    assert len(rows) == len(kept)
    schema_fields = list(json.loads(
        __import__("orthopost.outputs.trace", fromlist=["load_schema"]).load_schema("orthopost.JointSample")
    )["properties"])
    assert list(rows[0]) == ["log_time_ns", *schema_fields]
    rho = np.array([[float(r[f"rho_{k}"]) if r[f"rho_{k}"] else np.nan for k in (1, 2, 3)] for r in rows])
    np.testing.assert_allclose(rho, result.joints.rho[kept], rtol=1e-9, equal_nan=True)
    assert [int(r["sample"]) for r in rows] == kept.tolist()
    assert [int(r["log_time_ns"]) for r in rows] == np.rint(result.plan.t[kept] * 1e9).astype(int).tolist()
    # nested Foxglove messages flatten with dotted names
    code, text = _run("trace", "export", str(trace_file), "--topic", "/diagnostics", "-o", "-")
    assert code == 0
    drows = list(csv.DictReader(io.StringIO(text)))
    assert len(drows) == len(result.diagnostics)
    assert {"timestamp.sec", "timestamp.nsec", "level", "message", "name", "file", "line"} <= set(drows[0])


def test_export_refuses_to_overwrite_the_trace_and_unknown_topics(trace_file):
    before = trace_file.read_bytes()
    code, out = _run("trace", "export", str(trace_file), "--topic", "/joints", "-o", str(trace_file))
    assert code == 2 and "IO004" in out
    assert trace_file.read_bytes() == before
    code, out = _run("trace", "export", str(trace_file), "--topic", "/nope", "-o", "-")
    assert code == 2 and "IO006" in out and "/joints" in out


def _png_size(data: bytes):
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    return struct.unpack(">II", data[16:24])


def test_plot_writes_a_png_of_the_documented_size_that_is_not_blank(trace_file, tmp_path):
    import matplotlib.image as mpimg

    out = tmp_path / "t.png"
    code, msg = _run("trace", "plot", str(trace_file), "-o", str(out), "--dpi", "60")
    assert code == 0, msg
    data = out.read_bytes()
    assert _png_size(data) == (14 * 60, 10 * 60)
    img = mpimg.imread(str(out))
    rgb = img[..., :3]
    non_white = (rgb < 0.95).any(axis=2).mean()
    assert 0.01 < non_white < 0.6, non_white
    # coloured data (lines), not only black axes
    saturation = rgb.max(axis=2) - rgb.min(axis=2)
    assert (saturation > 0.3).mean() > 0.001


@pytest.mark.parametrize("damage", ["garbage", "truncated", "corrupt_chunk", "missing", "empty"])
def test_bad_files_are_a_diagnostic_and_exit_2_without_traceback(trace_file, tmp_path, damage):
    data = trace_file.read_bytes()
    bad = tmp_path / "bad.mcap"
    if damage == "garbage":
        bad.write_bytes(b"this is not an mcap file\n" * 10)
    elif damage == "truncated":
        bad.write_bytes(data[: len(data) // 2])
    elif damage == "empty":
        bad.write_bytes(b"")
    elif damage == "corrupt_chunk":
        with open(trace_file, "rb") as f:
            ci = make_reader(f).get_summary().chunk_indexes[0]
        b = bytearray(data)
        b[ci.chunk_start_offset + ci.chunk_length - 20] ^= 0x55
        bad.write_bytes(bytes(b))
    for cmd in (["info"], ["export", "--topic", "/joints", "-o", str(tmp_path / "x.csv")],
                ["plot", "-o", str(tmp_path / "x.png")]):
        r = CliRunner().invoke(main, ["trace", cmd[0], str(bad), *cmd[1:]])
        assert r.exit_code == 2, (damage, cmd, r.output)
        assert "Traceback" not in r.output and r.exception is None or isinstance(r.exception, SystemExit)
        assert ("IO001" if damage == "missing" else "IO006") in r.output
    assert not (tmp_path / "x.csv").exists() and not (tmp_path / "x.png").exists()
