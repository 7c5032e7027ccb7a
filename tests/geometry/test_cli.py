"""orthopost workspace / plot workspace / --fixture options through click's CliRunner."""

import io

import click
import numpy as np
import pytest
from click.testing import CliRunner

trimesh = pytest.importorskip("trimesh")
pytest.importorskip("skimage")

from orthopost.cli import main
from orthopost.cli._fixture import fixture_diagnostics, fixture_options, load_fixtures_or_exit


def test_workspace_writes_watertight_meshes_holding_the_cube(tmp_path):
    out = tmp_path / "cond.stl"
    r = CliRunner().invoke(main, ["workspace", "-o", str(out), "--kind", "conditioned", "--resolution", "8"])
    assert r.exit_code == 0, r.output
    mesh = trimesh.load(out)
    assert mesh.is_watertight
    # machine frame: the prescribed cube is +-99.8 mm about machine zero (corners on the edge)
    c = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * 99.8 * 0.98
    assert mesh.contains(c).all()
    line = [ln for ln in r.stdout.splitlines() if ln.startswith("conditioned")][0].split("\t")
    assert float(line[1]) == pytest.approx(mesh.volume / 1e3, rel=1e-3)  # cm³
    assert [float(v) for v in line[4:]] == pytest.approx(mesh.bounds.ravel(), abs=0.01)


def test_workspace_two_meshes_and_glb(tmp_path):
    r = CliRunner().invoke(main, ["workspace", "-o", str(tmp_path / "ws.ply"), "--resolution", "10"])
    assert r.exit_code == 0, r.output
    reach, cond = (trimesh.load(tmp_path / f"ws-{k}.ply") for k in ("reachable", "conditioned"))
    assert reach.volume > cond.volume > 0
    r = CliRunner().invoke(main, ["workspace", "-o", str(tmp_path / "ws.glb"), "--resolution", "10",
                                  "--psi-bounds", "0.6,1.8"])
    assert r.exit_code == 0, r.output
    scene = trimesh.load(tmp_path / "ws.glb")
    assert set(scene.geometry) == {"reachable", "conditioned"}
    # tighter bounds, smaller conditioned workspace (GLB in metres)
    assert scene.geometry["conditioned"].volume * 1e9 < cond.volume


@pytest.mark.parametrize("args", [["--psi-bounds", "2,1"], ["--psi-bounds", "x"], ["--resolution", "0.2"],
                                  ["-o", "w.xyz"]])
def test_workspace_bad_usage_exits_2(tmp_path, args):
    base = ["workspace", "-o", str(tmp_path / "w.stl")]
    r = CliRunner().invoke(main, base + args)
    assert r.exit_code == 2


def test_plot_workspace_png(tmp_path):
    pytest.importorskip("matplotlib")
    out = tmp_path / "maps.png"
    r = CliRunner().invoke(main, ["plot", "workspace", "-o", str(out), "--resolution", "6", "--dpi", "50",
                                  "--slices", "-60,10"])
    assert r.exit_code == 0, r.output
    from PIL import Image  # matplotlib's own dependency

    im = np.asarray(Image.open(out).convert("RGB"), dtype=float)
    assert im.shape[1] == round(4.2 * 2 * 50) and im.shape[0] == round(11.0 * 50)
    assert im.std() > 20  # not blank
    assert len(np.unique(im.reshape(-1, 3), axis=0)) > 200  # colour maps, not just lines


def test_fixture_options_report_the_contact(tmp_path):
    from orthopost.densify import densify
    from orthopost.gcode.toolpath import SegmentKind, Source, toolpath_from_records
    from orthopost.kinematics import evaluate
    from orthopost.machine import default_machine
    from types import SimpleNamespace

    # a 1 x 1 x 0.5 inch block placed under the plunge: top at z = -30 mm
    block = trimesh.creation.box(bounds=[[-0.5, -0.5, 0.0], [0.5, 0.5, 0.5]])
    path = tmp_path / "block.stl"
    block.export(path)
    machine = default_machine()
    recs = [dict(kind=SegmentKind.LINE, start=(0, 0, 60), end=(0, 0, 20), line=7, feed=500)]
    tp = toolpath_from_records(recs, Source("p.ngc", "", 7))
    s = densify(tp)
    result = SimpleNamespace(toolpath=tp, samples=s, joints=evaluate(s, machine), machine=machine)
    seen = {}

    @click.command()
    @click.option("--before", default="b")
    @fixture_options
    @click.option("--after", default="a")
    def cmd(before, fixtures, after):
        assert (before, after) == ("b", "a")
        seen["diags"] = fixture_diagnostics(result, load_fixtures_or_exit(fixtures))

    r = CliRunner().invoke(cmd, ["--fixture", str(path), "--fixture-units", "in",
                                 "--fixture-offset", "0,0,-42.7"])
    assert r.exit_code == 0, r.output
    (d,) = seen["diags"]
    # the tool tip ends at 20 - 60 = -40 mm, the block's top at -42.7 + 12.7 = -30 mm; inside a
    # 12.7 mm thick block the distance field creases 1.35 mm from the ball's centre: a quarter
    # of the 2 mm grid spacing is the documented accuracy there
    assert d.code == "CL001" and d.line == 7 and d.value == pytest.approx(10.0, abs=0.5)
    r = CliRunner().invoke(cmd, ["--fixture", str(tmp_path / "missing.stl")])
    assert r.exit_code == 2
