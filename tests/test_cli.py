"""The ``getup`` command line: exit codes, messages, and output folders that lose nothing."""

from __future__ import annotations

import ast
import inspect
import json
import os
import re
import resource
import shutil
import signal
import subprocess
import sys

import pytest

from ocp.storage import staged

QUICK = ("standing_to_supine", "--N", "15")  # a few seconds once its derivatives are compiled


def run(*args, prefix=(), **kwargs):
    return subprocess.run([*prefix, sys.executable, "-m", "ocp.cli", *args], capture_output=True, text=True,
                          timeout=300, **kwargs)


def snapshot(folder) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.is_file()}


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    """A folder written by a quick `getup solve` over an older output and a file of the user's."""
    folder = tmp_path_factory.mktemp("cli") / "out"
    folder.mkdir()
    (folder / "notes.txt").write_text("mine")
    (folder / "heel.png").write_text("a stale figure")
    out = run("solve", *QUICK, "--quiet", "--out", str(folder))
    assert out.returncode == 0, out.stderr
    return folder


@pytest.fixture
def good(saved, tmp_path):
    """A copy of ``saved`` to spoil."""
    return shutil.copytree(saved, tmp_path / "good")


@pytest.fixture
def older(tmp_path):
    """A folder with an earlier output in it, for tests that never get as far as writing."""
    folder = tmp_path / "good"
    folder.mkdir()
    for name in ("result.json", "result.npz", "animation.html", "notes.txt"):
        (folder / name).write_text(f"old {name}")
    return folder


def test_tasks_prints_the_weights_under_the_names_solve_and_sweep_take():
    from ocp.humanoid import humanoid_task
    from ocp.explore.sweeps import parse_grid

    out = run("tasks")
    assert out.returncode == 0, out.stderr
    lines = out.stdout.split("\n\n")[0].splitlines()  # the built-in tasks, then the task file's keys
    assert len(lines) == 4
    for line in lines:
        name, weights = line.split()[0], line.split("; weights ")[1]
        printed = {term: ast.literal_eval(value) for term, value in re.findall(r"(\w+) (\([^)]*\)|[^,]+)", weights)}
        assert list(printed) == ["L_u", "L_qd", "L_qdd", "L_yH"]
        assert set(parse_grid([f"{term}=1" for term in printed])) == set(printed)  # names a grid sweeps
        task = humanoid_task(name)
        task.with_weights(printed)  # names weights= takes (an unknown one raises)
        assert {t.name: t.weight for t in task.costs} == printed  # under each name, that term's weight


# -- bad input: exit 2, naming the argument ------------------------------------------------------

def test_report_compares_backends_and_prints_graph_sizes():
    out = run("report", "--states", "5")
    assert out.returncode == 0, out.stderr
    assert "Closed form vs Pinocchio at 5 random states" in out.stdout
    line = next(row for row in out.stdout.splitlines() if row.strip().startswith("all"))
    assert float(line.split()[-1]) < 1e-9
    assert "forward_dynamics" in out.stdout and "(ABA)" in out.stdout
    assert "supine" in out.stdout and "prone" in out.stdout


@pytest.mark.parametrize("args, message", [
    (("report", "--states", "0"), "argument --states: must be a positive integer, got 0"),
    (("report", "--seed", "-1"), "argument --seed: must be a non-negative integer, got -1"),
    (("solve", "standing_to_supine", "--out", ""), "argument --out: must name a folder, got ''"),
    (("solve", "standing_to_supine", "--N", "x", "--out", "d"), "argument --N: must be an integer, got 'x'"),
])
def test_bad_arguments_are_named_without_a_traceback(args, message, tmp_path):
    out = run(*args, cwd=tmp_path)
    assert out.returncode == 2
    assert f"getup {args[0]}: error: {message}" in out.stderr and "Traceback" not in out.stderr
    assert os.listdir(tmp_path) == []  # `--out ''` wrote nothing into the current folder


# -- output that cannot be written: exit 3 before any solving ------------------------------------

def refused_before_solving(out, message):
    assert out.returncode == 3, out.stderr
    assert out.stderr == f"getup solve: could not write output: {message}\n"
    assert out.stdout == ""  # with --verbose a solve would have printed its stage header and Ipopt's log


def test_out_that_is_a_file_or_under_a_file_is_refused_before_solving(tmp_path):
    file = tmp_path / "file"
    file.write_text("x")
    for target in (file, file / "sub"):
        out = run("solve", "standing_to_supine", "--verbose", "--out", str(target))
        refused_before_solving(out, f"{file} is a file, not a folder")
    assert file.read_text() == "x" and os.listdir(tmp_path) == ["file"]


def test_out_in_a_read_only_folder_is_refused_before_solving(tmp_path, unprivileged):
    parent = tmp_path / "ro"
    parent.mkdir()
    parent.chmod(0o555)
    try:
        out = run("solve", "standing_to_supine", "--verbose", "--out", str(parent / "out"), prefix=unprivileged)
        refused_before_solving(out, f"{parent / 'out'}: permission denied (in its parent folder "
                                    f"{os.path.realpath(parent)})")
    finally:
        parent.chmod(0o755)
    assert os.listdir(parent) == []


def test_out_that_is_read_only_is_refused_before_solving_naming_it_as_given(older, unprivileged):
    before = snapshot(older)
    older.chmod(0o555)  # its files are writable, the folder is not
    try:
        out = run("solve", "standing_to_supine", "--verbose", "--out", "good", prefix=unprivileged, cwd=older.parent)
        refused_before_solving(out, "good: permission denied")
    finally:
        older.chmod(0o755)
    assert snapshot(older) == before
    assert sorted(os.listdir(older.parent)) == ["good"]  # no lock file, no staging folder


def _copy_of(saved: Path, out: Path) -> Path:
    """An older Result, with a file of the user's beside it, at ``out``."""
    out.mkdir()
    for name in ("result.json", "result.npz", "notes.txt"):
        shutil.copy2(saved / name, out)
    return out


@pytest.mark.solve
def test_a_full_disk_is_refused_before_any_work_and_leaves_nothing(saved, small_disk):
    out = _copy_of(saved, small_disk.path / "out")
    small_disk.fill()
    before = snapshot(out)
    refused_before_solving(run("solve", "standing_to_supine", "--verbose", "--out", str(out)),
                           f"{out}: no space left on device")
    plotted = run("plot", str(out))
    assert plotted.returncode == 3, plotted.stderr
    assert plotted.stderr == f"getup plot: could not write output: {out}: no space left on device\n"
    assert sorted(os.listdir(small_disk.path)) == ["filler", "out"]  # no lock file, no staging folder
    assert snapshot(out) == before


@pytest.mark.solve
def test_a_disk_that_fills_while_writing_exits_3_naming_out(saved, small_disk):
    out = _copy_of(saved, small_disk.path / "out")
    before = snapshot(out)
    small_disk.fill(pages_left=1)  # the lock file's pid fits, a figure does not
    plotted = run("plot", str(out))
    assert plotted.returncode == 3, plotted.stderr
    assert re.fullmatch(rf"getup plot: could not write output: {out}/\w+\.png: no space left on device\n",
                        plotted.stderr), plotted.stderr
    small_disk.fill(pages_left=2)  # and the lock of Result.save's own staging: its result.npz does not
    solved = run("solve", *QUICK, "--quiet", "--out", str(out))
    assert solved.returncode == 3, solved.stderr
    assert solved.stderr == f"getup solve: could not write output: {out}/result.npz: no space left on device\n"
    assert sorted(os.listdir(small_disk.path)) == ["filler", "out"]
    assert snapshot(out) == before


def test_a_folder_another_process_is_writing_is_refused_before_solving(older):
    before = snapshot(older)
    with staged(older, replaces=()):  # this test process is the other writer (and changes nothing)
        out = run("solve", "standing_to_supine", "--verbose", "--out", str(older))
    refused_before_solving(out, f"{older} is being written by another process (pid {os.getpid()})")
    assert snapshot(older) == before


# -- writing -------------------------------------------------------------------------------------

@pytest.mark.solve
def test_a_read_only_out_that_can_be_written_keeps_its_mode(good, overrides_modes):
    good.chmod(0o555)
    try:
        out = run("plot", str(good))
        assert out.returncode == 0, out.stderr
        assert good.stat().st_mode & 0o7777 == 0o555
    finally:
        good.chmod(0o755)

@pytest.mark.solve
def test_solve_replaces_its_outputs_and_keeps_the_users_files(saved):
    from ocp.result import Result
    from ocp.storage import OUTPUT_FILES

    assert Result.load(saved).success
    assert {p.name for p in saved.iterdir()} == OUTPUT_FILES | {"notes.txt"}
    assert (saved / "notes.txt").read_text() == "mine"
    assert (saved / "heel.png").read_bytes().startswith(b"\x89PNG")  # the stale figure was replaced
    assert sorted(os.listdir(saved.parent)) == ["out"]  # no staging folder or lock left


@pytest.mark.solve
def test_a_figure_that_cannot_be_written_exits_3_and_keeps_the_old_folder(good):
    before = snapshot(good)
    # A file-size limit that lets the Result through and stops the first figure.
    limit = max(len(before["result.npz"]), len(before["result.json"])) + 1024
    assert limit < len(before["filmstrip.png"])

    def limited():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # EFBIG instead of being killed
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    # --no-compile: generating C writes files, which the limit would stop before the solve; so would
    # the Pinocchio backend's Functions (test_urdf.py has that case), hence the closed forms.
    out = run("solve", *QUICK, "--quiet", "--no-compile", "--backend", "closed_form", "--out", str(good),
              preexec_fn=limited,
              env=dict(os.environ, PYTHONDONTWRITEBYTECODE="1"))
    assert out.returncode == 3, out.stderr
    assert out.stderr.splitlines()[-1] == f"getup solve: could not write output: {good}/filmstrip.png: file-size limit"
    assert "Traceback" not in out.stderr
    assert snapshot(good) == before
    assert sorted(os.listdir(good.parent)) == ["good"]


@pytest.mark.solve
def test_plot_into_the_results_own_folder_keeps_the_result_and_the_users_files(good, tmp_path):
    before = snapshot(good)
    (good / "filmstrip.png").unlink()
    out = run("plot", str(good))
    assert out.returncode == 0, out.stderr
    after = snapshot(good)
    assert after.keys() == before.keys()
    for name in ("result.npz", "result.json", "notes.txt"):
        assert after[name] == before[name]
    # Figures beside another Result would pass for its figures: refused before drawing anything.
    other = shutil.copytree(good, tmp_path / "other")
    out = run("plot", str(good), "--out", str(other))
    assert out.returncode == 2 and f"{other} holds another saved Result" in out.stderr
    assert snapshot(other) == after


@pytest.mark.solve
def test_plot_names_an_active_point_the_result_does_not_have(good):
    meta = json.loads((good / "result.json").read_text())
    meta["active"] = [*meta["active"], "foo"]
    (good / "result.json").write_text(json.dumps(meta))
    before = snapshot(good)
    out = run("plot", str(good))
    assert out.returncode == 2, out.stderr
    assert out.stderr == (f"getup plot: error: corrupt Result: {good / 'result.json'}: active point 'foo' is not "
                          f"one of the Result's points ({', '.join(meta['point_names'])})\n")
    assert snapshot(good) == before


# -- a failed solve says so ----------------------------------------------------------------------

@pytest.mark.solve
def test_figures_and_page_of_a_failed_solve_say_failed(saved, tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ocp.result import Result
    from viz import figures
    from viz.animation import export_html

    def titles(result):
        out = []
        for make in figures.FIGURES.values():
            fig = make(result)
            out.append(fig.axes[0].get_title())
            plt.close(fig)
        return out

    result = Result.load(saved)
    assert result.success and not any("FAILED" in t for t in titles(result))
    assert "FAILED" not in export_html(result, tmp_path / "ok.html").read_text()

    result.phases[-1].success = False
    mark = f"FAILED ({result.status})"
    assert all(t.startswith(mark) for t in titles(result))
    page = export_html(result, tmp_path / "failed.html").read_text()
    assert f"<title>{mark} getup: {result.task}</title>" in page
    assert f'<div id="failed">{mark}: ' in page.split("<script>")[0]  # the banner, above the scene


# -- interrupted: exit 130, the folder as it was -------------------------------------------------

def test_ctrl_c_during_the_solve_leaves_the_folder_as_it_was(older, monkeypatch, capsys):
    import ocp.strategies
    from ocp.cli import main

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(ocp.strategies, "solve", interrupted)
    before = snapshot(older)
    try:
        code = main(["solve", "standing_to_supine", "--quiet", "--out", str(older)])
    except KeyboardInterrupt:
        pytest.fail("the CLI let KeyboardInterrupt through")
    assert code == 130
    assert capsys.readouterr().err == f"getup solve: interrupted; {older} left as it was\n"
    assert snapshot(older) == before
    assert sorted(os.listdir(older.parent)) == ["good"]


@pytest.mark.solve
def test_sigint_during_ipopt_leaves_the_folder_as_it_was(good):
    before = snapshot(good)
    proc = subprocess.Popen([sys.executable, "-m", "ocp.cli", "solve", "standing_to_supine", "--verbose",
                             "--out", str(good)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=dict(os.environ, PYTHONUNBUFFERED="1"))
    try:
        for line in proc.stdout:
            if line.startswith("iter"):  # Ipopt's first table header: it is iterating
                proc.send_signal(signal.SIGINT)
                break
        _, err = proc.communicate(timeout=300)
    finally:
        proc.kill()
    assert proc.returncode == 130, err
    assert err.splitlines()[-1] == f"getup solve: interrupted; {good} left as it was"
    assert snapshot(good) == before


def test_tree_size_counts_shared_subexpressions_again():
    import casadi as ca

    from robot.report import tree_size

    x, y = ca.SX.sym("x"), ca.SX.sym("y")
    z = x + y
    f = ca.Function("f", [x, y], [z + ca.sin(z)])  # the example of the thesis's Figure 3.1
    assert tree_size(f) == 8  # +(+(x, y), sin(+(x, y))) written out
    assert f.n_nodes() < tree_size(f)


# -- any robot: task files -----------------------------------------------------------------------

from test_task_file import BAD, acrobot_copy, edited  # noqa: E402,F401 (acrobot_copy is a fixture)

UNKNOWN = ("unknown task 'nope'; choose one of prone_to_standing, standing_to_prone, supine_to_standing, "
           "standing_to_supine or give a .toml task file")


def test_tasks_says_how_to_write_a_task_file():
    import robot
    from ocp import task_file

    out = run("tasks")
    assert out.returncode == 0, out.stderr
    text = out.stdout.split("\n\n", 1)[1]
    assert str(robot.EXAMPLES / "acrobot.toml") in text
    for key in [*task_file.MODEL_KEYS, *task_file.TASK_KEYS, *task_file.SHORTHANDS]:
        assert re.search(rf"^  {key} |\b{key} = W\b", text, re.MULTILINE), key


@pytest.mark.parametrize("command", [["solve"], ["sweep", "--grid", "T=1"], ["mpc"]])
def test_an_unknown_task_gets_one_message_everywhere(command, tmp_path, capsys):
    from ocp.cli import BAD_INPUT, main

    assert main([command[0], "nope", *command[1:], "--out", str(tmp_path / "out")]) == BAD_INPUT
    assert capsys.readouterr().err == f"getup {command[0]}: error: {UNKNOWN}\n"
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("old, new, message", [case[1:] for case in BAD[:5]] + [(None, None, None)],
                         ids=[case[0] for case in BAD[:5]] + ["backend"])
def test_a_bad_task_file_exits_2_in_one_line_before_any_work(acrobot_copy, tmp_path, capsys, old, new, message):
    from ocp.cli import BAD_INPUT, main

    extra = []
    if old is None:  # a URDF is Pinocchio's
        extra, message = ["--backend", "closed_form"], "only the pinocchio backend loads, not closed_form"
    else:
        edited(acrobot_copy, old, new)
    assert main(["solve", str(acrobot_copy), *extra, "--out", str(tmp_path / "out")]) == BAD_INPUT
    err = capsys.readouterr().err
    assert err.startswith(f"getup solve: error: {acrobot_copy}: ") and err.count("\n") == 1, err
    assert message.split(" {")[0] in err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("grid, message", [
    ("L_yH=1,2", "--grid L_yH: task 'acrobot_swing_up' has no cost term L_yH; its costs are L_u, L_qd"),
    ("foot.mu=0.5", "--grid foot.mu: task 'acrobot_swing_up' has no feet (a FootConstraint) to change"),
    ("backend=closed_form", "the sweep runs on the given model 'acrobot': its runs cannot set a backend"),
])
def test_a_sweep_setting_the_robot_lacks_is_named_before_it_starts(acrobot_copy, tmp_path, capsys, grid, message):
    from ocp.cli import BAD_INPUT, main

    assert main(["sweep", str(acrobot_copy), "--grid", grid, "--out", str(tmp_path / "sweep")]) == BAD_INPUT
    assert capsys.readouterr().err == f"getup sweep: error: {message}\n"
    assert not (tmp_path / "sweep").exists()


def test_a_push_on_a_link_the_robot_lacks_is_refused_before_any_work(acrobot_copy, tmp_path, capsys):
    from ocp.cli import BAD_INPUT, main

    out = tmp_path / "out"
    assert main(["mpc", str(acrobot_copy), "--push", "nose,1,0,0.5,0.1", "--out", str(out)]) == BAD_INPUT
    err = capsys.readouterr().err
    assert err.startswith("getup mpc: error: --push nose: ") and err.count("\n") == 1, err
    assert not out.exists()


def test_choices_and_defaults_are_their_registries():
    import argparse

    import robot
    from ocp import mpc
    from ocp.cli import parser
    from ocp.contacts import FORMULATIONS
    from ocp.formulation import INACTIVE_POLICIES
    from ocp.problem import SOLVERS
    from ocp.strategies import one_call
    from ocp.transcriptions import TRANSCRIPTIONS

    commands = next(a for a in parser()._actions if isinstance(a, argparse._SubParsersAction)).choices
    options = {name: {a.dest: a for a in commands[name]._actions} for name in ("solve", "mpc")}
    for name in ("solve", "mpc"):
        assert options[name]["backend"].choices == robot.BACKENDS
    assert tuple(options["solve"]["transcription"].choices) == tuple(TRANSCRIPTIONS)
    assert tuple(options["solve"]["contacts"].choices) == tuple(FORMULATIONS)
    assert tuple(options["solve"]["inactive"].choices) == INACTIVE_POLICIES
    assert tuple(options["solve"]["solver"].choices) == SOLVERS
    assert tuple(options["mpc"]["mode"].choices) == mpc.MODES
    assert tuple(options["mpc"]["hessian"].choices) == mpc.HESSIANS
    solve = parser().parse_args(["solve", "t", "--out", "d"])
    signature = {k: p.default for k, p in inspect.signature(one_call.solve).parameters.items()}
    for name in ("backend", "contacts", "inactive", "transcription", "max_intervals", "coarse", "solver"):
        assert getattr(solve, name) == signature[name], name
    closed = parser().parse_args(["mpc", "t", "--out", "d"])
    signature = {k: p.default for k, p in inspect.signature(mpc.closed_loop).parameters.items()}
    for name in ("settle", "mode", "hessian", "damping"):
        assert getattr(closed, name) == signature[name], name
    assert closed.backend == robot.DEFAULT_BACKEND


def test_coarse_none_and_its_deprecated_spelling_0(capsys):
    from ocp.cli import parser

    coarse = lambda *value: parser().parse_args(["solve", "t", "--out", "d", *value]).coarse  # noqa: E731
    assert coarse() == "auto" and coarse("--coarse", "25") == 25 and coarse("--coarse", "none") is None
    assert capsys.readouterr().err == ""
    assert coarse("--coarse", "0") is None
    assert capsys.readouterr().err == "getup: --coarse 0 is deprecated, write --coarse none\n"


@pytest.mark.solve
def test_solve_check_and_plot_a_task_file(acrobot_copy, tmp_path):
    from ocp.result import Result

    out, unchecked = tmp_path / "out", tmp_path / "unchecked"
    solved = run("solve", str(acrobot_copy), "--quiet", "--out", str(out))
    assert solved.returncode == 0, solved.stderr
    result = Result.load(out)
    assert result.success and result.model["name"] == "acrobot" and result.q.shape == (41, 2)
    assert result.options["task_file"] == str(acrobot_copy.resolve())
    assert result.options["pseudo_static"] is False  # the shoulder has no motor: D by default
    checked = run("check", str(out), "--tol", "1")
    assert checked.returncode == 0, checked.stderr
    assert checked.stdout.startswith("acrobot_swing_up: interval errors: angle max")
    (out / "filmstrip.png").unlink()
    plotted = run("plot", str(out))
    assert plotted.returncode == 0, plotted.stderr
    assert (out / "filmstrip.png").read_bytes().startswith(b"\x89PNG")
    # Without its fidelity report, plot re-integrates it on the robot rebuilt from the file.
    assert run("solve", str(acrobot_copy), "--quiet", "--no-fidelity", "--no-figures",
               "--out", str(unchecked)).returncode == 0
    plotted = run("plot", str(unchecked))
    assert plotted.returncode == 0, plotted.stderr
    assert (unchecked / "fidelity.png").is_file()

    acrobot_copy.rename(tmp_path / "moved.toml")
    gone = (f"the Result of 'acrobot_swing_up' was solved from the task file {acrobot_copy.resolve()}, which is "
            "not there any more: put it back to rebuild the robot\n")
    moved = run("check", str(out))
    assert (moved.returncode, moved.stderr) == (2, f"getup check: error: {gone}")
    moved = run("plot", str(unchecked))
    assert (moved.returncode, moved.stderr) == (2, f"getup plot: error: {gone}")
    assert run("plot", str(out)).returncode == 0  # a Result with its report needs no robot to draw


@pytest.mark.solve
def test_sweep_a_task_file_on_its_own_robot(acrobot_copy, tmp_path):
    from ocp.result import Result

    out = tmp_path / "sweep"
    swept = run("sweep", str(acrobot_copy), "--grid", "T=3.5,4", "--workers", "1", "--out", str(out), "--csv")
    assert swept.returncode == 0, swept.stderr
    assert re.search(r"^wrote 2 rows to .*runs.parquet and .*runs.csv \(2 succeeded, 0 failed\)", swept.stdout,
                     re.MULTILINE), swept.stdout
    assert len((out / "runs.csv").read_text().strip().splitlines()) == 3  # a header and the two runs
    results = [Result.load(folder) for folder in (out / "runs").iterdir()]
    assert sorted(r.t[-1] for r in results) == [3.5, 4.0]
    for result in results:
        assert result.success and result.model["name"] == "acrobot" and result.q.shape == (41, 2)
        assert result.options["pseudo_static"] is False
    run_folder = next((out / "runs").iterdir())
    checked = run("check", str(run_folder))  # a run's Result rebuilds the robot from its task file
    assert checked.returncode == 0, checked.stderr


@pytest.mark.solve
def test_mpc_of_a_task_file(tmp_path):
    from ocp.result import Result

    import robot

    for name in ("cartpole.toml", "cartpole.urdf"):
        shutil.copy(robot.EXAMPLES / name, tmp_path)
    path = tmp_path / "cartpole.toml"  # the pole's joint is continuous: no bounds, which each re-plan keeps
    out = tmp_path / "out"
    closed = run("mpc", str(path), "--N", "20", "--settle", "0.5", "--out", str(out))
    assert closed.returncode == 0, closed.stderr
    assert Result.load(out / "closed_loop").success  # within 2 degrees of the goal, at rest
    plan = Result.load(out / "plan")
    assert plan.success and plan.q.shape == (21, 2) and plan.options["task_file"] == str(path.resolve())
    for name in ("closed_loop", "open_loop"):
        assert Result.load(out / name).model["name"] == "cartpole"
    assert {"tracking.png", "resolve_times.png", "animation.html"} <= set(os.listdir(out))


def test_a_reader_that_goes_away_ends_the_command_quietly():
    """`getup tasks | true`: the pipe's reader closes at once; no traceback, the shell's code 141."""
    out = subprocess.run(f"{sys.executable} -m ocp.cli tasks | true; exit ${{PIPESTATUS[0]}}", shell=True,
                         executable="/bin/bash", capture_output=True, text=True, timeout=120)
    assert out.returncode == 141 and out.stderr == "", out.stderr
