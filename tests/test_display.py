"""Rich display: a notebook executed by a real kernel shows a Linkage and a SynthesisResult as an
image and a table, and ``result.animate()`` as matplotlib's JavaScript animation."""

from __future__ import annotations

import base64
import dataclasses
import subprocess
import sys
from pathlib import Path

import pytest

from linkage_micp.display import inline_animation, linkage_html
from linkage_micp.references import four_bar

from test_plotting import LOCKED

ROOT = Path(__file__).resolve().parents[1]
PNG = b"\x89PNG\r\n\x1a\n"

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")
pytest.importorskip("ipykernel")

CELLS = [
    "import linkage_micp as lm\nlinkage = lm.four_bar()\nlinkage",
    "target = lm.simulate(lm.four_bar(), 8).end_effector_path\n"
    "result = lm.synthesize(target, max_nodes=4, micp=False, time_limit=20, seed=0)\nresult",
    "result.animate(frames=6)",
]


@pytest.fixture(scope="module")
def outputs() -> list[dict]:
    """The display data of each cell of a notebook run by nbclient in an IPython kernel."""
    notebook = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell(code) for code in CELLS])
    nbclient.NotebookClient(notebook, timeout=240, kernel_name="python3",
                            resources={"metadata": {"path": str(ROOT)}}).execute()
    return [next(o for o in cell.outputs if o.output_type == "execute_result")["data"] for cell in notebook.cells]


@pytest.mark.slow
@pytest.mark.parametrize("cell", [0, 1], ids=["Linkage", "SynthesisResult"])
def test_notebook_shows_an_image_and_a_table(outputs, cell):
    data = outputs[cell]
    assert base64.b64decode(data["image/png"]).startswith(PNG)
    html = data["text/html"]
    assert "<table" in html and '<img src="data:image/png;base64,' in html


@pytest.mark.slow
def test_notebook_tables_say_what_they_show(outputs):
    linkage_table, result_table = outputs[0]["text/html"], outputs[1]["text/html"]
    assert all(f"<td>{node_id}</td>" in linkage_table for node_id in four_bar().ids)
    assert "<td>verified linkage</td><td>yes</td>" in result_table and "rms_rel" in result_table


@pytest.mark.slow
def test_result_animate_is_an_inline_javascript_animation(outputs):
    html = outputs[2]["text/html"]
    assert "<script" in html and html.count("data:image/png;base64,") == 6


def test_import_linkage_micp_imports_no_jupyter_nor_matplotlib():
    code = ("import sys, linkage_micp\n"
            "print(sorted(m for m in ('IPython', 'ipykernel', 'matplotlib', 'ezdxf', 'playwright') if m in sys.modules))")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert run.stdout.strip() == "[]"


def test_a_locking_linkage_is_displayed_with_its_table():
    html = linkage_html(LOCKED)
    assert "<td>n4</td><td>movable (end effector)</td>" in html and html.count("<img") == 1


def test_animation_of_a_linkage_has_one_frame_per_step():
    assert inline_animation(four_bar(), frames=4).html.count("data:image/png;base64,") == 4


@pytest.mark.slow
def test_a_result_without_a_linkage_shows_its_table_and_refuses_to_animate():
    from linkage_micp.errors import LinkageMicpError
    from linkage_micp.kinematics import simulate
    from linkage_micp.synthesis import synthesize

    result = synthesize(simulate(four_bar(), 8).end_effector_path, max_nodes=4, micp=False, time_limit=20)
    empty = dataclasses.replace(result, linkage=None, verification=None)
    assert empty._repr_png_() is None
    html = empty._repr_html_()
    assert "<td>verified linkage</td><td>none found</td>" in html and "<img" not in html
    with pytest.raises(LinkageMicpError, match="found no verified linkage"):
        empty.animate()
