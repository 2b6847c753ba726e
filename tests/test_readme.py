"""The README's example runs, and its graph-size table is what `getup report` computes."""

from __future__ import annotations

import contextlib
import io
import re
from pathlib import Path

from robot.report import graph_sizes

README = Path(__file__).resolve().parents[1] / "README.md"


def test_readme_python_example_runs():
    blocks = re.findall(r"```python\n(.*?)```", README.read_text(), re.S)
    assert blocks, "README has no python example"
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        exec(compile(blocks[0], "README.md", "exec"), {})
    value = float(re.search(r"largest difference: (\S+)", out.getvalue()).group(1))
    assert value < 1e-9
    assert f"prints `largest difference: {value:.1e}`" in README.read_text()


def test_readme_graph_sizes_are_current(models):
    text = README.read_text()
    rows = {"inverse dynamics": "inverse_dynamics", "mass matrix": "mass_matrix",
            "bias C v + G": "bias", "forward dynamics": "forward_dynamics"}
    cf, pn = graph_sizes(models["closed_form"]), graph_sizes(models["pinocchio"])
    for label, name in rows.items():
        line = next(row for row in text.splitlines() if row.startswith(f"| {label} |"))
        numbers = [int(x) for x in re.findall(r"\b\d+\b", line.split("|", 2)[2])]
        assert numbers[:4] == [*cf[name], *pn[name]], f"README row '{label}' is out of date"


def test_readme_posture_shifts_are_current(models):
    import math

    from robot import postures

    text = README.read_text()
    for name in postures.POSTURES:
        line = next(row for row in text.splitlines() if row.startswith(f"| {name} |"))
        _, shift = postures.nearest_feasible(models["closed_form"], postures.nominal(name), postures.CONTACTS[name])
        expected = "0" if shift == 0 else f"{math.degrees(shift):+.3f}°".replace("-", "−")
        assert f"| {expected} |" in line, f"README posture row '{name}' is out of date ({expected})"
