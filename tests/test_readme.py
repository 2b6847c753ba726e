"""The README's example runs, and its graph-size table is what `getup report` computes."""

from __future__ import annotations

import contextlib
import io
import re
from pathlib import Path

from robot.report import graph_sizes

README = Path(__file__).resolve().parents[1] / "README.md"


def test_readme_python_examples_run_and_print_what_it_says():
    text = README.read_text()
    blocks = list(re.finditer(r"```python\n(.*?)```\n\nprints `([^`]*)`", text, re.S))
    assert len(blocks) >= 2, "README's python examples must each be followed by what they print"
    for block in blocks:
        out = io.StringIO()
        with contextlib.redirect_stdout(out):
            exec(compile(block.group(1), "README.md", "exec"), {})
        assert out.getvalue().strip() == block.group(2), f"README example prints {out.getvalue().strip()!r}"
    value = float(re.search(r"prints `largest difference: (\S+)`", text).group(1))
    assert value < 1e-9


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
