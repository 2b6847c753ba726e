"""The README's example runs, its graph-size table is what `getup report` computes, and the
committed outputs it shows are what its commands write now."""

from __future__ import annotations

import contextlib
import io
import re
from pathlib import Path

import numpy as np
import pytest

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


DOCS = README.parent / "docs"


@pytest.mark.solve
def test_the_committed_results_are_what_the_readmes_commands_write_now(tmp_path, models):
    """docs/ holds what the README shows, written by its main job and its `getup mpc` command:
    solved again now, the same options (Ipopt's included), phases and cost come out, so a change
    that alters what those commands write must regenerate them."""
    from ocp.cli import main
    from ocp.humanoid import humanoid_task
    from ocp.problem import Problem
    from ocp.result import Result

    assert main(["solve", "supine_to_standing", "--out", str(tmp_path / "o"), "--no-figures", "--quiet"]) == 0
    mpc_plan = Problem(humanoid_task("supine_to_standing").with_options(N=200), models["pinocchio"]).solve()
    for committed, now in ((Result.load(DOCS / "supine_to_standing"), Result.load(tmp_path / "o")),
                           (Result.load(DOCS / "supine_to_standing_mpc" / "plan"), mpc_plan)):
        assert (committed.backend, committed.options) == (now.backend, now.options)
        assert [(p.name, p.status, p.iterations) for p in committed.phases] == \
            [(p.name, p.status, p.iterations) for p in now.phases]
        assert sum(committed.costs.values()) == pytest.approx(sum(now.costs.values()), rel=1e-6)


@pytest.mark.solve
def test_the_committed_mujoco_runs_are_what_the_readmes_commands_write_now(tmp_path):
    """docs/supine_to_standing_feet (getup solve --foot-margin) and docs/supine_to_standing_mujoco
    (getup execute of it): planned and executed again now, the same plan and the same outcome."""
    from ocp.cli import main
    from ocp.result import Result

    assert main(["solve", "supine_to_standing", "--N", "200", "--foot-margin", "0.02", "--no-figures", "--quiet",
                 "--out", str(tmp_path / "plan")]) == 0
    committed, now = Result.load(DOCS / "supine_to_standing_feet"), Result.load(tmp_path / "plan")
    assert committed.definition == now.definition and committed.options == now.options
    assert sum(committed.costs.values()) == pytest.approx(sum(now.costs.values()), rel=1e-6)
    main(["execute", str(tmp_path / "plan"), "--controller", "feedback", "--no-figures", "--out", str(tmp_path / "run")])
    committed, now = Result.load(DOCS / "supine_to_standing_mujoco" / "feedback"), Result.load(tmp_path / "run" / "feedback")
    # the same motion (MuJoCo is deterministic on one machine; contacts may round otherwise elsewhere)
    for run in (committed, now):
        assert run.validation["simulation"]["failure"] is None
        assert max(run.validation["simulation"]["final_angle_errors"]) < np.radians(2.0)
    assert committed.validation["engine"]["worst_tilt"] == pytest.approx(now.validation["engine"]["worst_tilt"], abs=0.01)
