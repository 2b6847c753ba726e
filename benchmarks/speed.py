"""How fast one solve is, where an iteration's time goes, and how it grows with N.

Four tables (Pinocchio backend, PS+D, augmented, minimal):

1. Each task at N = 100: the Ipopt time (median of --repeats in one process), the whole process
   (a fresh ``python`` that imports, loads the cached compiled derivatives, builds and solves;
   median of --repeats), and the same for the *naive CasADi build*: the same NLP written as one
   inlined SX graph handed to ``nlpsol("ipopt")`` with casadi's own automatic derivatives, no
   generated code and no block structure (what the thesis's formulation gives when typed
   straight into casadi), run once per task (--naive-repeats); beside it, the floor of any whole
   process (a fresh ``python -c "import ocp"``).
2. Per Ipopt iteration: milliseconds in each function evaluation (casadi's ``t_wall_nlp_*``) and
   in the rest, split by Ipopt's timing statistics into the search direction (MUMPS
   factorisations and solves) and Ipopt's other work; MUMPS factorisations per iteration (counted
   in Ipopt's journal) and the search direction's time per factorisation, from the runs of table 1.
3. Each task started from the full dynamics on N // 4 intervals instead of the pseudo-static
   phase: iterations, time, and which local optimum it reaches.
4. supine_to_standing for N in --sizes on the default path (``coarse="auto"``), one row per phase:
   iterations, status, time per iteration, factorisations per iteration, and per 100 intervals
   (constant if linear in N) the functions' time per iteration and once, the search direction's
   time per factorisation and the size of MUMPS's factor. Runs are stopped after --max-wall s of
   Ipopt (``max_wall_time``) and say so.

    python benchmarks/speed.py [--repeats 3] [--naive-repeats 1] [--sizes 100 200 400 700 1000 2000]
    python benchmarks/speed.py --one TASK --impl ours|naive [--N N] [--start plain|auto|coarse]   # JSON
    python benchmarks/speed.py --workspace [--repeats 3] [--sizes 100 200 400 700 1000 1500 2000]

With --workspace, instead: MUMPS's workspace, Ipopt's default (``mumps_mem_percent`` 1000: eleven
times the factor's estimate) against ours (20, MUMPS's own default, ``ocp.problem.IPOPT_DEFAULTS``),
side by side and interleaved: ms per iteration of supine_to_standing's dynamic phase from the
straight line at each N (20 iterations, per 100 intervals), and each task's default path at N = 100
(section "speed-workspace").
"""

from __future__ import annotations

import argparse
import json
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
from datetime import date

sys.path.insert(0, os.path.dirname(__file__))

FUNCTIONS = ("nlp_f", "nlp_g", "nlp_grad_f", "nlp_jac_g", "nlp_hess_l")
FACTORIZATION = "Calling MUMPS-2 for numerical factorization"  # a line of Ipopt's journal, level 7
FACTOR_SIZE = re.compile(r"Number of doubles for MUMPS to hold factorization \(INFO\(9\)\) = (\d+)")
SEARCH_DIRECTION = re.compile(r"ComputeSearchDirection\.*:.*wall: *([0-9.]+)\)")  # Ipopt's timing statistics


def naive(nlp):
    """Replace ``nlp``'s solver by nlpsol over its whole problem inlined into one SX graph."""
    import casadi as ca

    problem = nlp.block.problem
    fg = ca.Function("fg", [problem["x"], problem["p"]], [problem["f"], problem["g"]]).expand()
    x, p = ca.SX.sym("x", problem["x"].numel()), ca.SX.sym("p", problem["p"].numel())
    f, g = fg(x, p)
    solvers = {}

    def solver(options, name, keep=True):  # keep: the block NLP's own cache flag; this one keeps every solver
        key = repr(sorted(options["ipopt"].items()))
        if key not in solvers:
            solvers[key] = ca.nlpsol(name, "ipopt", {"x": x, "p": p, "f": f, "g": g}, options)
        return solvers[key]

    nlp.solver = solver


def one(task_name: str, impl: str, N: int, max_wall: float | None, start: str = "plain") -> dict:
    """Build and solve once in this process; what it took.

    ``start``: "plain" is PS+D from the linear guess (``Problem.solve``, even at N = 2000), "auto" the
    default path (``ocp.solve``'s: a coarse start on N // 10 intervals above 1000), "coarse" the full
    dynamics on N // 4 intervals, then on N (``ocp.strategies.coarse_start``).
    Ipopt's journal (level 7, a temporary file) gives each phase's count of MUMPS factorisations,
    the size of the factor and the search direction's time.
    """
    import robot
    from ocp.humanoid import humanoid_task
    from ocp.problem import Problem
    from ocp.strategies.coarse import auto_intervals, coarse_start

    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as folder:
        journal = os.path.join(folder, "ipopt.txt")
        ipopt = {"output_file": journal, "file_print_level": 7, "file_append": "yes",
                 "print_timing_statistics": "yes"}
        if max_wall:
            ipopt["max_wall_time"] = float(max_wall)
        problem = Problem(humanoid_task(task_name).with_options(N=N), robot.humanoid("pinocchio"),
                          compiled=(impl == "ours"), ipopt=ipopt)
        if impl == "naive":
            for static in (True, False):
                naive(problem.nlp(static))
        intervals = auto_intervals(problem) if start == "auto" else N // 4 if start == "coarse" else None
        result = (coarse_start(problem, intervals, pseudo_static=start != "coarse") if intervals
                  else problem.solve())
        with open(journal) as text:  # one chunk per Ipopt run, each ending with its EXIT line
            runs = text.read().split("EXIT:")[:-1]
    if len(runs) != len(result.phases):
        raise RuntimeError(f"Ipopt's journal has {len(runs)} runs, the result {len(result.phases)} phases")
    factorizations = [run.count(FACTORIZATION) for run in runs]
    factor_mb = [8e-6 * max(map(int, FACTOR_SIZE.findall(run)), default=0) for run in runs]
    searching = [float(SEARCH_DIRECTION.search(run)[1]) for run in runs]
    coarse = result.options.get("coarse", N)
    phases = [{"name": ph.name, "iterations": ph.iterations, "wall": ph.wall_time, "status": ph.status,
               "factorizations": n, "factor_mb": mb, "search": search,
               "intervals": coarse if ph.name.startswith("coarse_") else N,
               **{k: ph.timings.get(f"t_wall_{k}", 0.0) for k in FUNCTIONS},
               "calls": {k: ph.timings.get(f"n_call_{k}", 0.0) for k in FUNCTIONS}}
              for ph, n, mb, search in zip(result.phases, factorizations, factor_mb, searching)]
    return {"task": task_name, "impl": impl, "N": N, "start": start, "success": result.success,
            "iterations": result.iterations, "ipopt": result.solve_time, "in_process": time.perf_counter() - t0,
            "phases": phases, "cost": result.total_cost}


def process(task_name: str, impl: str, N: int = 100, max_wall: float | None = None, start: str = "plain") -> dict:
    """``one`` in a fresh interpreter; adds its whole wall time, start-up and imports included."""
    t0 = time.perf_counter()
    cmd = [sys.executable, __file__, "--one", task_name, "--impl", impl, "--N", str(N), "--start", start]
    if max_wall:
        cmd += ["--max-wall", str(max_wall)]
    out = subprocess.run(cmd, capture_output=True, text=True, check=True)
    record = json.loads(out.stdout.strip().splitlines()[-1])
    record["process"] = time.perf_counter() - t0
    return record


def per_iteration(records: list[dict]) -> dict[str, float]:
    """Median over runs of ms per iteration in each function, the search direction and Ipopt's
    other work, all phases, and of factorisations per iteration and ms of the search direction per
    factorisation."""
    shares = {k: [] for k in (*FUNCTIONS, "search", "other", "total", "factorizations", "per_factorization")}
    for r in records:
        its = max(sum(ph["iterations"] for ph in r["phases"]), 1)
        factorizations = max(sum(ph["factorizations"] for ph in r["phases"]), 1)
        wall = sum(ph["wall"] for ph in r["phases"])
        spent = {k: sum(ph[k] for ph in r["phases"]) for k in FUNCTIONS}
        for k in FUNCTIONS:
            shares[k].append(1000 * spent[k] / its)
        search = 1000 * sum(ph["search"] for ph in r["phases"])
        shares["search"].append(search / its)
        shares["other"].append(1000 * (wall - sum(spent.values())) / its - search / its)
        shares["total"].append(1000 * wall / its)
        shares["factorizations"].append(factorizations / its)
        shares["per_factorization"].append(search / factorizations)
    return {k: statistics.median(v) for k, v in shares.items()}


def import_time(repeats: int) -> float:
    """Median wall time of a fresh ``python -c "import ocp"``: the floor of any whole process."""
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-c", "import ocp"], check=True)
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main() -> int:
    from ocp.humanoid import TASK_NAMES
    from sections import machine, write_section

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--naive-repeats", type=int, default=1)
    parser.add_argument("--sizes", type=int, nargs="*", default=[100, 200, 400, 700, 1000, 2000])
    parser.add_argument("--max-wall", type=float, default=600.0)
    parser.add_argument("--tasks", nargs="*", default=list(TASK_NAMES), choices=list(TASK_NAMES))
    args = parser.parse_args()

    process("standing_to_supine", "ours", N=100)  # compiles the derivatives if the cache is cold
    floor = import_time(5)
    speed, breakdown, coarse = [], [], []
    columns = (*FUNCTIONS, "search", "other", "total", "factorizations", "per_factorization")
    for name in args.tasks:
        ours = [process(name, "ours") for _ in range(args.repeats)]
        naive_runs = [process(name, "naive") for _ in range(args.naive_repeats)]
        ipopt = statistics.median(r["ipopt"] for r in ours)
        whole = statistics.median(r["process"] for r in ours)
        naive_whole = statistics.median(r["process"] for r in naive_runs)
        naive_ipopt = statistics.median(r["ipopt"] for r in naive_runs)
        speed.append(f"| {name} | {ours[0]['iterations']} | {ipopt:.2f} | {whole:.2f} | "
                     f"{naive_runs[0]['iterations']} | {naive_ipopt:.1f} | {naive_whole:.1f} | "
                     f"{naive_whole / whole:.0f}x | {naive_whole / 50:.2f} | {'yes' if ipopt < 1.0 else 'no'} |")
        print(speed[-1], flush=True)
        b, nb = per_iteration(ours), per_iteration(naive_runs)
        breakdown.append(f"| {name} | ours | " + " | ".join(f"{b[k]:.2f}" for k in columns) + " |")
        breakdown.append("| | naive | " + " | ".join(f"{nb[k]:.2f}" for k in columns) + " |")
        print(breakdown[-2], breakdown[-1], sep="\n", flush=True)
        fast = [process(name, "ours", start="coarse") for _ in range(args.repeats)]
        fast_ipopt = statistics.median(r["ipopt"] for r in fast)
        its = " + ".join(str(ph["iterations"]) for ph in fast[0]["phases"])
        fast_whole = statistics.median(r["process"] for r in fast)
        coarse.append(f"| {name} | {its} | {fast_ipopt:.2f} | {fast_whole:.2f} | {fast[0]['cost']:.0f} | "
                      f"{ours[0]['cost']:.0f} | {'yes' if fast_ipopt < 1.0 else 'no'} |")
        print(coarse[-1], flush=True)

    growth = []
    for N in args.sizes:
        r = process("supine_to_standing", "ours", N=N, max_wall=args.max_wall, start="auto")
        for ph in r["phases"]:
            its, n = max(ph["iterations"], 1), ph["intervals"]
            f_ms = 1000 * sum(ph[k] for k in FUNCTIONS) / its
            once = 1000 * sum(ph[k] / max(ph["calls"][k], 1) for k in FUNCTIONS)  # each function once
            growth.append(f"| {N} | {ph['name']} ({n} intervals) | {ph['iterations']} ({ph['status']}) | "
                          f"{ph['wall']:.1f} | {1000 * ph['wall'] / its:.1f} | {ph['factorizations'] / its:.2f} | "
                          f"{100 * f_ms / n:.2f} | {100 * once / n:.2f} | "
                          f"{100 * 1000 * ph['search'] / max(ph['factorizations'], 1) / n:.2f} | "
                          f"{100 * ph['factor_mb'] / n:.2f} |")
            print(growth[-1], flush=True)

    command = (f"`python benchmarks/speed.py --repeats {args.repeats} --naive-repeats {args.naive_repeats} "
               f"--sizes {' '.join(map(str, args.sizes))} --max-wall {args.max_wall:g}`")
    text = "\n".join([
        "## Speed of one solve, and how it grows with N",
        "",
        f"{command} on {date.today()}; {machine()}. Pinocchio backend, PS+D, augmented, minimal.",
        "Ours: compiled per-piece derivatives from the warm cache. Naive: the same NLP inlined into one SX graph "
        "and given to `nlpsol(\"ipopt\")` with casadi's automatic derivatives (no generated code, no block "
        "structure). Whole process: a fresh interpreter that imports, builds and solves. Naive Ipopt is its first "
        "solve, which includes casadi building the naive NLP's derivatives (in the next table's \"other\").",
        "",
        f"| task | iterations | Ipopt (s, median of {args.repeats}) | whole process (s) | naive iterations | "
        f"naive Ipopt (s) | naive whole process (s) | whole process, naive / ours | 50x needs (s) | under 1 s |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
        *speed,
        "",
        f"A fresh `python -c \"import ocp\"` alone takes {floor:.2f} s (median of 5): the floor of any whole "
        "process, against the column \"50x needs\".",
        "",
        "Per Ipopt iteration (both phases), median over the runs above: milliseconds in each function evaluation "
        "(casadi's timers), in computing the search direction (Ipopt's timing statistics: MUMPS factorisations and "
        "solves) and in Ipopt's other work (line search, convergence checks, vector operations); MUMPS "
        "numerical factorisations per iteration (Ipopt's journal: more than one when the inertia is corrected); "
        "milliseconds of the search direction per factorisation.",
        "",
        "| task | build | f | g | grad f | jac g | hess L | search direction | other | total | "
        "factorisations per iteration | search direction per factorisation |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
        *breakdown,
        "",
        f"A coarse start instead of the pseudo-static phase: the full dynamics on N // 4 = 25 intervals from the "
        f"linear guess, sampled onto N = 100, then the full dynamics there (`solve(coarse=25, pseudo_static=False)`, "
        f"CLI `--coarse 25 --direct`; median of {args.repeats}). The cost column says which local optimum it finds.",
        "",
        "| task | iterations (coarse + fine) | Ipopt (s) | whole process (s) | cost | cost with PS+D | under 1 s |",
        "| --- | --- | --- | --- | --- | --- | --- |",
        *coarse,
        "",
        f"supine_to_standing against N, the default path (`coarse=\"auto\"`: above 1000 intervals the coarse "
        f"phases first; Ipopt stopped after {args.max_wall:g} s), one row per phase. Linear in N means flat "
        "per-100-interval columns.",
        "",
        "| N | phase | iterations (status) | Ipopt (s) | ms per iteration | factorisations per iteration | "
        "functions, ms per iteration per 100 intervals | the five functions once, ms per 100 intervals | "
        "search direction, ms per factorisation per 100 intervals | MUMPS factor, MB per 100 intervals |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
        *growth,
    ])
    print(text)
    write_section("speed", text)
    return 0


WORKSPACES = (1000, 20)  # mumps_mem_percent: Ipopt's default, then ours (ocp.problem.IPOPT_DEFAULTS)
WORKSPACE_ITERATIONS = 20


def workspace(argv) -> int:
    """Ipopt's default MUMPS workspace against ours, interleaved, medians of --repeats."""
    import robot
    from ocp import strategies
    from ocp.humanoid import TASK_NAMES, humanoid_task
    from ocp.problem import IPOPT_DEFAULTS, Problem
    from sections import machine, write_section

    parser = argparse.ArgumentParser()
    parser.add_argument("--workspace", action="store_true")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--sizes", type=int, nargs="+", default=[100, 200, 400, 700, 1000, 1500, 2000])
    args = parser.parse_args(argv)
    assert IPOPT_DEFAULTS["mumps_mem_percent"] == WORKSPACES[-1], "ours is the package's default"
    model = robot.humanoid("pinocchio")
    growth, first = [], {}
    for N in args.sizes:
        task = humanoid_task("supine_to_standing").with_options(N=N)
        problems = {w: Problem(task, model, ipopt={"max_iter": WORKSPACE_ITERATIONS, "mumps_mem_percent": w})
                    for w in WORKSPACES}
        times = {w: [] for w in WORKSPACES}
        for _ in range(args.repeats):
            for w, problem in problems.items():
                phase = problem.solve(pseudo_static=False).phases[0]
                times[w].append(1000 * phase.wall_time / phase.iterations)
        ms = {w: statistics.median(t) for w, t in times.items()}
        per = {w: 100 * ms[w] / N for w in WORKSPACES}
        first = first or per
        growth.append(f"| {N} | " + " | ".join(f"{ms[w]:.1f} | {per[w]:.1f} | {per[w] / first[w]:.2f}" for w in WORKSPACES)
                      + f" | {100 * (1 - ms[WORKSPACES[-1]] / ms[WORKSPACES[0]]):.0f} |")
        print(growth[-1], flush=True)
    tasks = []
    for name in TASK_NAMES:
        runs = {w: [] for w in WORKSPACES}
        for _ in range(args.repeats):
            for w in WORKSPACES:
                runs[w].append(strategies.solve(name, model=model, fidelity=False, ipopt={"mumps_mem_percent": w}))
        its = {w: " + ".join(str(ph.iterations) for ph in runs[w][0].phases) for w in WORKSPACES}
        wall = {w: statistics.median(sum(ph.wall_time for ph in r.phases) for r in runs[w]) for w in WORKSPACES}
        tasks.append(f"| {name} | " + " | ".join(f"{its[w]} | {wall[w]:.2f} | {runs[w][0].total_cost:.2f}"
                                               for w in WORKSPACES) + " |")
        print(tasks[-1], flush=True)
    old, new = WORKSPACES
    text = "\n".join([
        "## MUMPS's workspace: Ipopt's default against ours",
        "",
        f"`python benchmarks/speed.py --workspace --repeats {args.repeats} --sizes {' '.join(map(str, args.sizes))}` "
        f"on {date.today()}; {machine()}. Ipopt allocates MUMPS a workspace `mumps_mem_percent` % larger than "
        f"MUMPS's estimate at every numerical factorisation: {old} by default (eleven times the estimate), {new} here "
        "(MUMPS's own default; Ipopt enlarges it and factorises again if MUMPS runs short). Both interleaved in one "
        f"process, medians of {args.repeats}. supine → standing's dynamic phase from the straight line, "
        f"{WORKSPACE_ITERATIONS} iterations, Pinocchio, augmented, minimal, midpoint "
        f"rule; per 100 intervals: ms per iteration × 100 / N, and its ratio to N = {args.sizes[0]}'s (linear in N: 1).",
        "",
        "| N | " + " | ".join(f"ms/it ({w} %) | per 100 intervals | ratio" for w in WORKSPACES) + " | saved (%) |",
        "|---:|" + "---:|" * (3 * len(WORKSPACES) + 1),
        *growth,
        "",
        "Each task's default path at N = 100 (PS+D; iterations of both phases, Ipopt's time, the cost):",
        "",
        "| task | " + " | ".join(f"iterations ({w} %) | Ipopt (s) | cost" for w in WORKSPACES) + " |",
        "| --- |" + " --- |" * (3 * len(WORKSPACES)),
        *tasks,
    ])
    print(text)
    print(f"wrote {write_section('speed-workspace', text)}")
    return 0


if __name__ == "__main__":
    if "--workspace" in sys.argv:
        sys.exit(workspace(sys.argv[1:]))
    if "--one" in sys.argv:
        parser = argparse.ArgumentParser()
        parser.add_argument("--one", required=True)
        parser.add_argument("--impl", choices=("ours", "naive"), required=True)
        parser.add_argument("--N", type=int, default=100)
        parser.add_argument("--max-wall", type=float, default=None)
        parser.add_argument("--start", choices=("plain", "auto", "coarse"), default="plain")
        a = parser.parse_args()
        print(json.dumps(one(a.one, a.impl, a.N, a.max_wall, a.start)))
        sys.exit(0)
    sys.exit(main())
