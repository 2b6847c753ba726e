"""The ``getup`` command line."""

from __future__ import annotations

import subprocess
import sys


def run(*args):
    return subprocess.run([sys.executable, "-m", "ocp.cli", *args], capture_output=True, text=True, timeout=300)


def test_report_compares_backends_and_prints_graph_sizes():
    out = run("report", "--states", "5")
    assert out.returncode == 0, out.stderr
    assert "Closed form vs Pinocchio at 5 random states" in out.stdout
    line = next(row for row in out.stdout.splitlines() if row.strip().startswith("all"))
    assert float(line.split()[-1]) < 1e-9
    assert "forward_dynamics" in out.stdout and "(ABA)" in out.stdout
    assert "supine" in out.stdout and "prone" in out.stdout


def test_bad_input_gives_a_message_not_a_traceback():
    out = run("report", "--states", "0")
    assert out.returncode == 2
    assert "getup report: error: --states must be at least 1" in out.stderr
    assert "Traceback" not in out.stderr


def test_tree_size_counts_shared_subexpressions_again():
    import casadi as ca

    from robot.report import tree_size

    x, y = ca.SX.sym("x"), ca.SX.sym("y")
    z = x + y
    f = ca.Function("f", [x, y], [z + ca.sin(z)])  # the example of the thesis's Figure 3.1
    assert tree_size(f) == 8  # +(+(x, y), sin(+(x, y))) written out
    assert f.n_nodes() < tree_size(f)
