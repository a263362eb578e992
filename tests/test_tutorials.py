"""Every cell of every tutorial (docs/tutorials/*.py, jupytext py:percent) runs, in a Jupyter kernel.

The tutorials read ``LINKAGE_MICP_TUTORIAL_QUICK=1`` and shorten their time limits; the site build
(``make docs``) runs them with their full limits. A cell that raises fails the test with the
cell's traceback; the tutorials assert what they claim (``assert result.ok`` and the like).
"""

from pathlib import Path

import pytest

jupytext = pytest.importorskip("jupytext")
nbclient = pytest.importorskip("nbclient")

TUTORIALS = sorted((Path(__file__).resolve().parents[1] / "docs" / "tutorials").glob("[0-9][0-9]_*.py"))


def test_the_five_tutorials_are_there():
    names = [path.stem for path in TUTORIALS]
    assert names == ["01_first_synthesis", "02_design_constraints", "03_custom_block", "04_several_answers",
                     "05_reading_a_certificate"]


@pytest.mark.slow
@pytest.mark.parametrize("path", TUTORIALS, ids=lambda path: path.stem)
def test_tutorial_runs(path, tmp_path, monkeypatch):
    monkeypatch.setenv("LINKAGE_MICP_TUTORIAL_QUICK", "1")  # the kernel inherits the environment
    notebook = jupytext.read(path)
    client = nbclient.NotebookClient(notebook, timeout=240, kernel_name="python3", allow_errors=False,
                                     resources={"metadata": {"path": str(tmp_path)}})
    client.execute()
    code = [cell for cell in notebook.cells if cell.cell_type == "code"]
    assert len(code) >= 5
    assert all(cell.execution_count for cell in code)  # every cell ran
    errors = [output for cell in code for output in cell.outputs if output.output_type == "error"]
    assert errors == []
