"""Every notebook executes in the shrunk mode CI uses (GETUP_QUICK=1); nothing is written back."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

pytestmark = pytest.mark.solve  # the notebooks solve tasks

RUNNER = Path(__file__).resolve().parents[1] / "notebooks" / "run.py"
spec = importlib.util.spec_from_file_location("notebook_runner", RUNNER)
runner = importlib.util.module_from_spec(spec)
spec.loader.exec_module(runner)


@pytest.mark.parametrize("path", runner.NOTEBOOKS, ids=lambda p: p.name)
def test_notebook_executes(path):
    book = runner.execute(path, quick=True)
    errors = [o for c in book.cells if c.cell_type == "code" for o in c.get("outputs", []) if o.output_type == "error"]
    assert not errors
    assert any(c.get("outputs") for c in book.cells if c.cell_type == "code")


def test_every_notebook_ends_with_a_conclusion():
    import nbformat

    for path in runner.NOTEBOOKS:
        last = nbformat.read(path, as_version=4).cells[-1]
        assert last.cell_type == "markdown" and last.source.startswith("## Conclusion"), path.name
