"""CAD export: the DXF and SVG read back with every joint where the kinematics puts it."""

from __future__ import annotations

import math
import subprocess
import sys
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from linkage_micp.cad import ANNOTATIONS, APP_ID, CRANK, GROUND, LAYERS, PATH, RODS, cad_drawing
from linkage_micp.cli import main
from linkage_micp.errors import DependencyError, OptionsError
from linkage_micp.kinematics import DENSE_STEPS, simulate
from linkage_micp.references import jansen, random_linkage

from test_plotting import LOCKED

ezdxf = pytest.importorskip("ezdxf")
SVG = "{http://www.w3.org/2000/svg}"


def _dxf_joints(path) -> tuple[dict[str, list[np.ndarray]], list[np.ndarray], set[str]]:
    """The DXF's pin-hole centres by node id, the crank centre's holes, and the layers of its entities."""
    msp = ezdxf.readfile(path).modelspace()
    nodes: dict[str, list[np.ndarray]] = {}
    centres = []
    for circle in msp.query("CIRCLE"):
        tags = [tag.value for tag in circle.get_xdata(APP_ID)]
        centre = np.array([circle.dxf.center.x, circle.dxf.center.y])
        if tags == ["crank_centre"]:
            centres.append(centre)
        else:
            assert tags[0] == "node"
            nodes.setdefault(tags[1], []).append(centre)
    return nodes, centres, {e.dxf.layer for e in msp}


@pytest.mark.parametrize("degrees", [0.0, 137.0])
def test_jansen_dxf_reads_back_with_every_joint_where_the_kinematics_puts_it(tmp_path, degrees):
    linkage = jansen()
    t = math.radians(degrees)
    path = linkage.to_dxf(tmp_path / "jansen.dxf", t=t)
    nodes, centres, layers = _dxf_joints(path)
    pose = simulate(linkage, [t]).positions[0]
    assert set(nodes) == set(linkage.ids)
    for node_id, holes in nodes.items():
        for centre in holes:
            assert np.max(np.abs(centre - pose[linkage.index(node_id)])) <= 1e-9
    assert centres and all(np.max(np.abs(c - linkage.motor.center)) <= 1e-9 for c in centres)
    assert layers == set(LAYERS) == {GROUND, CRANK, RODS, PATH, ANNOTATIONS}


@pytest.mark.parametrize("seed, nodes", [(1, 5), (2, 6), (3, 8)])
def test_random_linkages_read_back_exactly_in_dxf_and_svg(tmp_path, seed, nodes):
    linkage = random_linkage(nodes, np.random.default_rng(seed))
    t = float(np.random.default_rng(seed).uniform(0, 2 * math.pi))
    pose = simulate(linkage, [t]).positions[0]
    found, _, _ = _dxf_joints(linkage.to_dxf(tmp_path / "l.dxf", t=t))
    root = ET.parse(linkage.to_svg(tmp_path / "l.svg", t=t)).getroot()
    for hole in root.iter(f"{SVG}circle"):
        if hole.get("data-node") is not None:
            found[hole.get("data-node")].append(np.array([float(hole.get("cx")), float(hole.get("cy"))]))
    assert set(found) == set(linkage.ids)
    for node_id, centres in found.items():
        assert np.max(np.abs(np.array(centres) - pose[linkage.index(node_id)])) <= 1e-9


def test_dxf_layers_hold_their_parts_and_the_dimensions_measure_the_rods(tmp_path):
    linkage = jansen()
    msp = ezdxf.readfile(linkage.to_dxf(tmp_path / "jansen.dxf", rod_width=2.0)).modelspace()
    links = msp.query("LWPOLYLINE").filter(lambda e: e.has_xdata(APP_ID))
    tags = {e.dxf.layer: [] for e in links}
    for link in links:
        tags[link.dxf.layer].append(tuple(tag.value for tag in link.get_xdata(APP_ID)))
    ids = linkage.ids
    assert sorted(tags[RODS]) == sorted(("rod", ids[p], ids[c]) for p, c in linkage.rods)
    assert tags[CRANK] == [("crank", ids[linkage.motor_index])]
    ground = msp.query(f'CIRCLE[layer=="{GROUND}"]')
    assert len(ground) == 1 + sum(n.kind == "fixed" for n in linkage.nodes)
    (path,) = msp.query(f'LWPOLYLINE[layer=="{PATH}"]')
    assert path.closed and len(path) == DENSE_STEPS
    np.testing.assert_allclose(np.array(path.get_points("xy")), simulate(linkage, DENSE_STEPS).end_effector_path,
                               atol=1e-9)
    lengths = sorted(round(d.get_measurement(), 9) for d in msp.query(f'DIMENSION[layer=="{ANNOTATIONS}"]'))
    expected = [linkage.motor.radius] + [length for n in linkage.nodes for length in n.lengths or ()]
    assert lengths == sorted(round(x, 9) for x in expected)
    # a link is a slot of the chosen width: its outline's straight sides are 2.0 apart
    corners = np.array(links.query(f'*[layer=="{RODS}"]')[0].get_points("xy"))
    assert np.hypot(*(corners[3] - corners[0])) == pytest.approx(2.0)


def test_svg_parses_with_the_same_joints_and_layers(tmp_path):
    linkage = jansen()
    t = math.radians(60.0)
    root = ET.parse(linkage.to_svg(tmp_path / "jansen.svg", t=t)).getroot()
    pose = simulate(linkage, [t]).positions[0]
    layers = [g.get("id") for g in root.iter(f"{SVG}g") if g.get("class") == "layer"]
    assert layers == list(LAYERS)
    seen = set()
    for hole in root.iter(f"{SVG}circle"):
        centre = np.array([float(hole.get("cx")), float(hole.get("cy"))])
        expected = linkage.motor.center if hole.get("data-node") is None else pose[linkage.index(hole.get("data-node"))]
        assert np.max(np.abs(centre - expected)) <= 1e-9
        seen.add(hole.get("data-node"))
    assert seen == {*linkage.ids, None}


def test_a_pose_that_does_not_assemble_and_a_bad_width_are_refused():
    with pytest.raises(OptionsError, match="does not assemble at t = 3.14159"):
        cad_drawing(LOCKED, math.pi)
    with pytest.raises(OptionsError, match="rod_width must be a positive number"):
        cad_drawing(jansen(), 0.0, rod_width=-1.0)


def test_a_locking_linkage_exports_its_path_as_the_runs_it_assembles():
    drawing = cad_drawing(LOCKED, 0.0)
    runs = [p for p in drawing.parts if p.layer == PATH]
    assert runs and not any(run.closed for run in runs)
    assert all(np.all(np.isfinite(run.points)) for run in runs)


def test_cli_export_writes_dxf_and_svg_and_reports_bad_input_in_one_line(tmp_path, capsys):
    source = jansen().save(tmp_path / "jansen.json")
    assert main(["export", str(source), "--format", "dxf", "--angle", "90", "--out", str(tmp_path / "j.dxf")]) == 0
    nodes, _, _ = _dxf_joints(tmp_path / "j.dxf")
    foot = simulate(jansen(), [math.pi / 2]).path("foot")[0]
    assert np.max(np.abs(nodes["foot"][0] - foot)) <= 1e-9
    assert main(["export", str(source), "--out", str(tmp_path / "j.svg")]) == 0   # format from the suffix
    ET.parse(tmp_path / "j.svg")
    capsys.readouterr()
    assert main(["export", str(source), "--rod-width", "0", "--out", str(tmp_path / "j.svg")]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "rod_width must be a positive number" in err
    assert main(["export", str(source), "--out", str(tmp_path / "j.png")]) == 1
    assert "--format dxf or --format svg" in capsys.readouterr().err


def test_import_linkage_micp_does_not_import_ezdxf():
    code = "import sys, linkage_micp; print('ezdxf' in sys.modules)"
    assert subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip() == "False"


def test_without_ezdxf_dxf_export_names_the_extra_to_install(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "ezdxf", None)   # import ezdxf now raises ImportError
    with pytest.raises(DependencyError, match=r"pip install 'linkage_micp\[cad\]'"):
        jansen().to_dxf(tmp_path / "j.dxf")
    source = jansen().save(tmp_path / "jansen.json")
    assert main(["export", str(source), "--out", str(tmp_path / "j.dxf")]) == 1
    assert "needs ezdxf" in capsys.readouterr().err
