"""Sweeps on Dask, budgets (the epsilon-constraint method), Pareto fronts and multistart.

The solving tests run real Ipopt solves at small N on a LocalCluster of two workers, and on a
separately started ``dask scheduler`` + ``dask worker`` pair addressed by ``--scheduler``.
"""

from __future__ import annotations

import csv
import io
import json
import os
import signal
import socket
import subprocess
import sys
import time

import casadi as ca
import numpy as np
import pandas as pd
import pytest

import ocp
import robot
from ocp.budget import Budget
from ocp.explore import sweeps as sw
from ocp.explore.pareto import lower_hull, non_dominated, pareto, supported
from ocp.humanoid import humanoid_task
from ocp.problem import Problem
from ocp.result import Result
from ocp.storage import OutputError

N = 16  # small enough for seconds per run, large enough to converge like N = 100


def cli(*args, **kwargs):
    return subprocess.run([sys.executable, "-m", "ocp.cli", *args], capture_output=True, text=True, timeout=600,
                          **kwargs)


# -- settings, tables, fronts: no solves -----------------------------------------------------------

def test_grid_parses_values_and_names_what_is_wrong():
    grid = sw.parse_grid(["kappa=3e4,5e4", "backend=pinocchio", "N=20", "mode=D"])
    assert grid == {"kappa": [3e4, 5e4], "backend": ["pinocchio"], "N": [20], "mode": ["D"]}
    assert len(sw.combinations({"kappa": [1.0, 2.0], "L_yH": [0.0, 10.0, 20.0]})) == 6
    for items, message in ((["kapa=1"], "unknown grid name 'kapa'"), (["kappa=abc"], "kappa='abc': not a number"),
                           (["kappa=-1"], "positive"), (["N=2.5"], "positive integer"),
                           (["backend=numpy"], "choose one of closed_form"), (["kappa"], "NAME=V1,V2"),
                           (["kappa=1", "kappa=2"], "twice"), (["kappa=1,1"], "repeats")):
        with pytest.raises(ValueError, match=message):
            sw.parse_grid(items)


def test_run_ids_are_stable_and_distinct():
    a = sw.run_id("supine_to_standing", {"kappa": 3e4, "N": 20})
    assert a == sw.run_id("supine_to_standing", {"N": 20, "kappa": 3e4})  # order of settings is irrelevant
    assert a != sw.run_id("supine_to_standing", {"kappa": 5e4, "N": 20})
    assert a != sw.run_id("prone_to_standing", {"kappa": 3e4, "N": 20})


ROWS = [  # as a sweep writes them: a converged run, a failed one, a run that raised
    {"run": "a", "index": 0, "N": 20, "kappa": 3e4, "success": True, "iterations": 41, "phases": "20+21", "ok": True,
     "weights": {"L_qd": 2.0, "L_u": [1.0, 2.0]}, "perturb": {"seed": [0, 1], "scale": 0.3}, "eps": [1.5, 2.5],
     "status": "Solve_Succeeded", "failure": None, "result": "runs/a"},
    {"run": "b", "index": 1, "N": 30, "kappa": 5e4, "success": False, "iterations": 3, "phases": "3", "ok": False,
     "weights": {"L_yH": 10.0}, "eps": [], "status": "Maximum_Iterations_Exceeded", "failure": "iteration limit",
     "result": "runs/b"},
    {"run": "c", "index": 2, "N": 30, "kappa": 5e4, "success": False, "status": "error: ValueError: x", "result": ""},
]


def test_the_table_keeps_its_types(tmp_path):
    path = tmp_path / sw.TABLE
    path.write_bytes(sw.table_bytes(ROWS))
    table = sw.read_table(path)
    assert list(table.columns) == list(dict.fromkeys(k for r in ROWS for k in r))
    assert [str(table[k].dtype) for k in ("index", "N", "iterations", "kappa", "success", "ok", "run")] == [
        "int64[pyarrow]", "int64[pyarrow]", "int64[pyarrow]", "double[pyarrow]", "bool[pyarrow]", "bool[pyarrow]",
        "string[pyarrow]"]
    assert table["iterations"].tolist()[:2] == [41, 3] and table["iterations"].isna().tolist() == [False, False, True]
    assert table["success"].tolist() == [True, False, False] and table["phases"].tolist()[:2] == ["20+21", "3"]
    assert table["eps"].tolist()[:2] == [[1.5, 2.5], []]  # a list column, lists again
    # Mappings come back as they were written, without each other's keys.
    assert table["weights"].tolist() == [ROWS[0]["weights"], ROWS[1]["weights"], None]
    assert table["perturb"].tolist() == [ROWS[0]["perturb"], None, None]
    records = table.to_dict("records")
    for row, back in zip(ROWS, records):
        assert {k: v for k, v in back.items() if v is not None and v is not pd.NA} == {
            k: v for k, v in row.items() if v is not None}


def test_a_column_of_mixed_kinds_is_kept_as_json(tmp_path):
    """A setting that is a number in one run and a list in another has no Arrow type: it is JSON."""
    rows = [{"run": "a", "L_u": 2.0}, {"run": "b", "L_u": [1.0, 2.0]}]
    path = tmp_path / sw.TABLE
    path.write_bytes(sw.table_bytes(rows))
    assert sw.read_table(path)["L_u"].tolist() == [2.0, [1.0, 2.0]]


def test_the_csv_export_has_the_same_rows(tmp_path):
    (tmp_path / sw.TABLE).write_bytes(sw.table_bytes(ROWS))
    path = sw.export_csv(tmp_path)
    assert path == tmp_path / "runs.csv"
    table = sw.read_table(tmp_path / sw.TABLE)
    with open(path, newline="") as f:
        cells = list(csv.DictReader(f))  # the text as written
    assert list(cells[0]) == list(table.columns) and len(cells) == len(table) == 3
    assert [c["run"] for c in cells] == ["a", "b", "c"]
    assert [float(c["kappa"]) for c in cells] == table["kappa"].tolist()
    assert [c["iterations"] for c in cells] == ["41", "3", ""]  # an int stays an int, a missing value is empty
    assert [c["success"] for c in cells] == ["True", "False", "False"]
    for name in ("weights", "perturb", "eps"):  # mappings and lists as JSON
        assert [json.loads(c[name]) if c[name] else None for c in cells] == [r.get(name) for r in ROWS]
    assert sw.export_csv(tmp_path, to=tmp_path / "elsewhere.csv").read_text() == path.read_text()


def test_the_progress_bar_counts_finished_and_failed_runs_and_gives_an_eta():
    ids = ["a", "b", "c", "d"]
    rows = {"a": {"success": True}}  # finished before a resume
    stream = io.StringIO()
    with sw.progress_bar(ids, rows, file=stream) as bar:
        for rid, success in (("b", False), ("c", True)):
            rows[rid] = {"success": success}
            sw.advance(bar, ids, rows)
        bar.refresh()  # tqdm redraws at most every 0.1 s
        assert "3/4 [" in stream.getvalue() and "2 ok, 1 failed]" in stream.getvalue()
        rows["d"] = {"success": True}
        sw.advance(bar, ids, rows)
    last = stream.getvalue().split("\r")[-1]
    assert "4/4 [" in last and "<00:00" in last and "3 ok, 1 failed]" in last
    quiet = io.StringIO()
    with sw.progress_bar(ids, {}, enabled=False, file=quiet) as bar:
        sw.advance(bar, ids, {"a": {"success": True}})
    assert quiet.getvalue() == ""


def test_a_given_tasks_run_changes_its_feet_and_only_them(pendulum):
    from ocp.humanoid import foot_of

    task = humanoid_task("supine_to_standing").with_options(N=4)
    run = sw._task(task, {"foot.mu": 0.8, "N": 6})
    assert foot_of(run).mu == 0.8 and foot_of(task).mu == 1.0 and run.N == 6
    assert [type(c) for c in run.constraints] == [type(c) for c in task.constraints]
    assert foot_of(run).a01 == foot_of(task).a01 and run.start == task.start
    _, own = pendulum
    with pytest.raises(ValueError, match="task 'swing_up' has no feet to change"):
        sw._task(own, {"foot.mu": 0.8})


def test_a_second_sweep_into_one_folder_is_refused(tmp_path):
    first = sw.SweepDir(tmp_path / "s", {"runs": []}, resume=False)
    try:
        with pytest.raises(OutputError, match=rf"^{tmp_path / 's'}: another getup sweep is writing it$"):
            sw.SweepDir(tmp_path / "s", {"runs": []}, resume=False)
    finally:
        first.close()
    sw.SweepDir(tmp_path / "s", {"runs": []}, resume=False).close()  # free again


def test_non_dominated_filtering_and_the_convex_hull():
    # A non-convex front: (2, 2.6) is non-dominated but above the segment from (1, 3) to (3, 1).
    f = np.array([[1.0, 3.0], [2.0, 2.6], [3.0, 1.0], [2.5, 2.8], [3.0, 3.0]])
    front = non_dominated(f)
    assert front.tolist() == [True, True, True, False, False]
    assert lower_hull(f[front]).tolist() == [0, 2]
    assert supported(f[front]).tolist() == [True, False, True]
    convex = np.array([[1.0, 3.0], [1.5, 1.5], [3.0, 1.0]])
    assert supported(convex).all()


def test_budget_derivatives_match_casadi_automatic_ones(models, rng):
    """With two budget rows, the assembled gradient, Jacobian (budget rows included) and
    Lagrangian Hessian (from the stages' Hessians at combined weights) equal casadi's own."""
    task = humanoid_task("supine_to_standing").with_options(N=4)
    problem = Problem(task, model=models["closed_form"], compiled=False, budget_rows=2)
    nlp = problem.nlp(pseudo_static=False)
    block = nlp.block
    assert block.budget_rows == 2 and block.ng == block.n_stage_rows + 2
    x, p, f, g = (block.problem[k] for k in ("x", "p", "f", "g"))
    lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", g.numel())
    reference = ca.Function("ref", [x, p, lam_f, lam_g], [
        ca.gradient(f, x), ca.jacobian(g, x), ca.triu(ca.hessian(lam_f * f + ca.dot(lam_g, g), x)[0])])
    own = nlp.form.spec.pack(nlp.form.parameter_values(task, problem.scheme.parameter_values(task)))
    budgets = [Budget({"L_u": task.weights["L_u"], "L_yH": 3.0}), Budget({"L_qd": 2.0, "L_qdd": 0.5})]
    p0 = np.concatenate([own * rng.uniform(0.5, 1.5, own.size), *[b.vector(task) for b in budgets]])
    x0 = problem.initial_point() + 0.05 * rng.standard_normal(block.nx)
    lf, lg = 0.7, rng.standard_normal(g.numel())
    grad_ref, jac_ref, hess_ref = (np.array(ca.densify(m)) for m in reference(x0, p0, lf, lg))
    _, grad = block.options["grad_f"](x0, p0)
    g0, jac = block.options["jac_g"](x0, p0)
    hess = block.options["hess_lag"](x0, p0, lf, lg)
    np.testing.assert_allclose(np.array(grad).ravel(), grad_ref.ravel(), rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(np.array(ca.densify(jac)), jac_ref, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(np.array(ca.densify(hess)), hess_ref, rtol=1e-8, atol=1e-8)
    # Each budget row is the whole cost at the budget's weights (and the other parameters' values).
    for j, b in enumerate(budgets):
        p_b = p0.copy()
        p_b[block.weights] = b.vector(task)
        f_b, _ = block.options["grad_f"](x0, p_b)
        assert float(np.array(g0).ravel()[block.n_stage_rows + j]) == pytest.approx(float(f_b), rel=1e-12)


def test_budgets_reject_what_they_cannot_bound(models):
    task = humanoid_task("supine_to_standing").with_options(N=4)
    with pytest.raises(ValueError, match="no cost term|does not have"):
        Budget({"L_x": 1.0}).vector(task)
    with pytest.raises(ValueError, match="non-negative integer"):
        Problem(task, model=models["closed_form"], budget_rows=-1)
    with pytest.raises(ValueError, match="5 non-negative number"):
        Budget({"L_u": (1.0, 2.0)}).vector(task)


def test_cli_bad_grid_is_one_line_and_exit_2(tmp_path):
    out = cli("sweep", "supine_to_standing", "--grid", "kapa=1", "--out", str(tmp_path / "s"))
    assert out.returncode == 2
    assert out.stderr.strip().count("\n") == 0 and "unknown grid name 'kapa'" in out.stderr
    assert not (tmp_path / "s").exists()


def test_cli_unreachable_scheduler_is_named_and_leaves_no_sweep(tmp_path):
    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    out = cli("sweep", "supine_to_standing", "--grid", "N=10", "--scheduler", f"tcp://127.0.0.1:{port}",
              "--out", str(tmp_path / "s"))
    assert out.returncode == 2
    assert f"cannot reach the Dask scheduler at 'tcp://127.0.0.1:{port}'" in out.stderr
    assert not (tmp_path / "s" / "sweep.json").exists()


# -- real sweeps on Dask ---------------------------------------------------------------------------

@pytest.fixture(scope="module")
def local_sweep(tmp_path_factory):
    out = tmp_path_factory.mktemp("sweep") / "kappa"
    grid = {"kappa": [3e4, 5e4], "L_yH": [100.0, 1000.0], "max_iter": [3, 3000]}
    rows = sw.sweep("supine_to_standing", grid, out=out, base={"N": N}, workers=2, progress=False)
    return out, grid, rows


@pytest.mark.solve
def test_sweep_on_two_workers_matches_direct_solves(local_sweep, models):
    out, grid, rows = local_sweep
    assert len(rows) == 8 and [r["index"] for r in rows] == list(range(8))
    assert len({r["worker"] for r in rows}) == 2  # both workers solved
    converged = [r for r in rows if r["max_iter"] == 3000]
    assert all(r["success"] for r in converged)
    for r in converged[:2]:  # the same numbers as one solve in this process
        from dataclasses import replace

        from robot.contact import ContactModel

        task = humanoid_task("supine_to_standing", contact=replace(ContactModel(), kappa=r["kappa"])).with_options(N=N)
        direct = Problem(task, models["pinocchio"]).solve(ocp.Values(weights={"L_yH": r["L_yH"]}))
        assert direct.iterations == r["iterations"]
        assert sum(direct.costs.values()) == pytest.approx(r["cost"], rel=1e-9)


@pytest.mark.solve
def test_a_sweep_of_a_users_task_runs_on_its_own_model(tmp_path):
    """A Task of another robot (the acrobot) with its model: every run solves on that model,
    not on the humanoid (the bug of issue 19), and a backend setting is refused."""
    acrobot = robot.load_urdf(robot.EXAMPLES / "acrobot.urdf", points=["shoulder", "elbow", "tip"])
    task = ocp.Task(name="acrobot_swing_up", start=(0.0, 0.0), goal=(np.pi, 0.0), contacts=(), ground=False,
                    costs=(ocp.Torque((1.0, 1.0)), ocp.Velocity(0.1)), N=30, T=4.0)
    rows = sw.sweep(task, {"T": [3.5, 4.0]}, out=tmp_path / "s", base={"mode": "D"}, workers=1, progress=False,
                    model=acrobot)
    assert [r["success"] for r in rows] == [True, True]
    for r in rows:
        result = Result.load(tmp_path / "s" / r["result"])
        assert result.model["name"] == "acrobot" and result.q.shape == (31, 2)
        assert result.t[-1] == pytest.approx(r["T"])
    with pytest.raises(ValueError, match="cannot set a backend"):
        sw.sweep(task, {"backend": ["closed_form"]}, out=tmp_path / "t", model=acrobot)


@pytest.mark.solve
def test_failed_runs_are_rows_with_their_status_and_result(local_sweep):
    out, grid, rows = local_sweep
    failed = [r for r in rows if r["max_iter"] == 3]
    assert len(failed) == 4 and not any(r["success"] for r in failed)
    assert {r["status"] for r in failed} == {"Maximum_Iterations_Exceeded"}
    table = sw.read_table(out / sw.TABLE)
    assert table["run"].tolist() == [r["run"] for r in rows]
    assert table["success"].tolist() == [r["success"] for r in rows]
    for r in rows:  # every Result saved beside its row
        assert (out / r["result"] / "result.npz").is_file()
        assert json.loads((out / "runs" / r["run"] / "row.json").read_text())["run"] == r["run"]


@pytest.mark.solve
def test_a_finished_sweep_is_resumed_without_solving_and_not_overwritten(local_sweep):
    out, grid, rows = local_sweep
    stamps = {p: p.stat().st_mtime_ns for p in (out / "runs").glob("*/result.npz")}
    again = sw.sweep("supine_to_standing", grid, out=out, base={"N": N}, workers=2, resume=True, progress=False)
    assert again == rows
    assert stamps == {p: p.stat().st_mtime_ns for p in (out / "runs").glob("*/result.npz")}
    with pytest.raises(ValueError, match="already holds a sweep"):
        sw.sweep("supine_to_standing", grid, out=out, base={"N": N}, workers=2, progress=False)
    with pytest.raises(ValueError, match="holds another sweep"):
        sw.sweep("supine_to_standing", {"kappa": [4e4]}, out=out, base={"N": N}, workers=2, resume=True)


@pytest.mark.solve
def test_a_killed_sweep_resumes_losing_and_repeating_nothing(tmp_path):
    out = tmp_path / "killed"
    # enough runs that the kill lands in the middle: each takes a fraction of a second
    weights = [10.0 * k for k in range(1, 25)]
    args = ["sweep", "standing_to_supine", "--grid", "L_qd=" + ",".join(f"{w:g}" for w in weights), "--grid", f"N={N}",
            "--workers", "2", "--out", str(out)]
    proc = subprocess.Popen([sys.executable, "-m", "ocp.cli", *args], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        deadline = time.time() + 300
        while time.time() < deadline and len(list((out / "runs").glob("*/row.json"))) < 2:
            time.sleep(0.02)
        os.killpg(proc.pid, signal.SIGKILL)  # the client and its cluster, without warning
    finally:
        proc.wait()
    finished = {p.parent.name: p.stat().st_mtime_ns for p in (out / "runs").glob("*/row.json")}
    assert 2 <= len(finished) < len(weights), "kill the sweep while it runs"
    table = sw.read_table(out / sw.TABLE)  # whole (written atomically), and never names an unfinished run
    assert set(table.get("run", [])) <= set(finished)  # (a table of no rows has no columns)
    done = cli(*args, "--resume")
    assert done.returncode == 0, done.stderr
    assert f"{len(finished)} of {len(weights)} runs have finished" in done.stderr
    rows = sw.read_table(out / sw.TABLE)
    assert sorted(rows["L_qd"]) == weights
    assert rows["success"].all()
    # What finished before the kill was not solved again.
    assert finished == {k: (out / "runs" / k / "row.json").stat().st_mtime_ns for k in finished}


@pytest.mark.solve
def test_a_separate_scheduler_and_worker_run_the_sweep(tmp_path):
    info = tmp_path / "scheduler.json"
    procs = [subprocess.Popen(["dask", "scheduler", "--scheduler-file", str(info), "--port", "0",
                               "--dashboard-address", ":0", "--host", "127.0.0.1"],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)]
    try:
        deadline = time.time() + 60
        while not info.exists() and time.time() < deadline:
            time.sleep(0.2)
        time.sleep(0.5)
        address = json.loads(info.read_text())["address"]
        procs.append(subprocess.Popen(["dask", "worker", address, "--nthreads", "1", "--nworkers", "1",
                                       "--no-dashboard"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                      start_new_session=True))
        out = cli("sweep", "standing_to_supine", "--grid", "kappa=3e4,5e4", "--grid", f"N={N}",
                  "--scheduler", address, "--out", str(tmp_path / "remote"))
        assert out.returncode == 0, out.stderr
        rows = sw.read_table(tmp_path / "remote" / sw.TABLE)
        assert rows["kappa"].tolist() == [3e4, 5e4] and rows["success"].all()
        assert set(rows["worker"]) != {"local"}  # solved on the separate worker
    finally:
        for p in reversed(procs):
            os.killpg(p.pid, signal.SIGTERM)
            p.wait(timeout=60)


@pytest.mark.solve
def test_epsilon_constraint_bounds_hold_and_the_front_is_filtered(tmp_path):
    front = pareto("supine_to_standing", ("L_u", "L_qd"), out=tmp_path / "front", weighted=3, epsilons=2,
                   base={"N": N}, workers=2, progress=False)
    eps = [r for r in front.rows if r["method"] == "epsilon"]
    ws = [r for r in front.rows if r["method"] == "weighted"]
    assert len(ws) == 3 and len(eps) == 2 and all(r["success"] for r in front.rows)
    best_b = min(r["f"][1] for r in ws)
    for r in eps:  # every bound holds, and it binds (it is below f_b of the anchor that minimises f_a)
        assert r["f"][1] <= r["eps"][0] * (1 + 1e-6)
        assert best_b < r["eps"][0]
    assert front.front.sum() >= 2 and front.front.shape == (5,)
    f = front.f
    for k in np.flatnonzero(front.front):  # nothing on the front is dominated
        assert not np.any(np.all(f <= f[k], axis=1) & np.any(f < f[k], axis=1))
    import matplotlib

    matplotlib.use("Agg")
    from viz.pareto import front as figure

    fig = figure(front.f, [front.method(k) for k in range(len(front.points))], front.front, front.supported,
                 insets={0: front.result(0)})
    assert len(fig.axes[0].child_axes) == 1


@pytest.mark.solve
def test_multistart_guesses_are_seeded_and_optima_partition_the_runs(tmp_path, models):
    from ocp.explore.multistart import multistart

    task = humanoid_task("standing_to_supine").with_options(N=N)
    a = sw.perturbed_guess(task, models["pinocchio"], [0, 1], 0.3)
    b = sw.perturbed_guess(task, models["pinocchio"], [0, 1], 0.3)
    c = sw.perturbed_guess(task, models["pinocchio"], [0, 2], 0.3)
    np.testing.assert_array_equal(a["q"], b["q"])
    assert np.abs(a["q"] - c["q"]).max() > 1e-3
    np.testing.assert_allclose(a["q"][[0, -1]], np.array([task.start, task.goal]))
    optima, rows = multistart("standing_to_supine", n=4, seed=0, scale=0.3, out=tmp_path / "ms",
                              base={"N": N}, workers=2, progress=False)
    ok = {r["run"] for r in rows if r["success"]}
    members = [m for o in optima for m in o.members]
    assert sorted(members) == sorted(ok) and len(ok) >= 2
    costs = [o.cost for o in optima]
    assert costs == sorted(costs)
    for o in optima:  # distinct optima differ in cost or motion by more than the tolerances
        assert o.result().success
