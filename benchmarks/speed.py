"""How fast one solve is, where an iteration's time goes, and how it grows with N.

Three tables (Pinocchio backend, PS+D, augmented, minimal):

1. Each task at N = 100: the Ipopt time (median of --repeats in one process), the whole process
   (a fresh ``python`` that imports, loads the cached compiled derivatives, builds and solves;
   median of --repeats), and the same for the *naive CasADi build*: the same NLP written as one
   inlined SX graph handed to ``nlpsol("ipopt")`` with casadi's own automatic derivatives, no
   generated code and no block structure (what the thesis's formulation gives when typed
   straight into casadi), run once per task (--naive-repeats).
2. Per Ipopt iteration: milliseconds in each function evaluation (casadi's ``t_wall_nlp_*``) and
   in the rest (MUMPS and Ipopt's own work), from the runs of table 1.
3. supine_to_standing for N in --sizes: iterations, status, time per iteration, and time per
   iteration per 100 intervals (constant if the cost of an iteration is linear in N). Runs are
   stopped after --max-wall s of Ipopt (``max_wall_time``) and say so.

    python benchmarks/speed.py [--repeats 3] [--naive-repeats 1] [--sizes 100 200 400 700 1000 2000]
    python benchmarks/speed.py --one TASK --impl ours|naive [--N N]   # one process, prints JSON
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from datetime import date

sys.path.insert(0, os.path.dirname(__file__))

FUNCTIONS = ("nlp_f", "nlp_g", "nlp_grad_f", "nlp_jac_g", "nlp_hess_l")


def naive(nlp):
    """Replace ``nlp``'s solver by nlpsol over its whole problem inlined into one SX graph."""
    import casadi as ca

    problem = nlp.block.problem
    fg = ca.Function("fg", [problem["x"], problem["p"]], [problem["f"], problem["g"]]).expand()
    x, p = ca.SX.sym("x", problem["x"].numel()), ca.SX.sym("p", problem["p"].numel())
    f, g = fg(x, p)
    solvers = {}

    def solver(options, name):
        key = repr(sorted(options["ipopt"].items()))
        if key not in solvers:
            solvers[key] = ca.nlpsol(name, "ipopt", {"x": x, "p": p, "f": f, "g": g}, options)
        return solvers[key]

    nlp.solver = solver


def one(task_name: str, impl: str, N: int, max_wall: float | None) -> dict:
    """Build and solve once in this process; what it took."""
    import robot
    from ocp.humanoid import humanoid_task
    from ocp.problem import Problem

    t0 = time.perf_counter()
    ipopt = {"max_wall_time": float(max_wall)} if max_wall else {}
    problem = Problem(humanoid_task(task_name).with_options(N=N), model=robot.humanoid("pinocchio"),
                      compiled=(impl == "ours"), ipopt=ipopt)
    if impl == "naive":
        for static in (True, False):
            naive(problem.nlp(static))
    result = problem.solve(fidelity=False, coarse=None)  # the plain PS+D path, even at N = 2000
    phases = [{"name": ph.name, "iterations": ph.iterations, "wall": ph.wall_time, "status": ph.status,
               **{k: ph.timings.get(f"t_wall_{k}", 0.0) for k in FUNCTIONS}} for ph in result.phases]
    return {"task": task_name, "impl": impl, "N": N, "success": result.success, "iterations": result.iterations,
            "ipopt": result.solve_time, "in_process": time.perf_counter() - t0, "phases": phases,
            "cost": sum(result.costs.values())}


def process(task_name: str, impl: str, N: int = 100, max_wall: float | None = None) -> dict:
    """``one`` in a fresh interpreter; adds its whole wall time, start-up and imports included."""
    t0 = time.perf_counter()
    cmd = [sys.executable, __file__, "--one", task_name, "--impl", impl, "--N", str(N)]
    if max_wall:
        cmd += ["--max-wall", str(max_wall)]
    out = subprocess.run(cmd, capture_output=True, text=True, check=True)
    record = json.loads(out.stdout.strip().splitlines()[-1])
    record["process"] = time.perf_counter() - t0
    return record


def per_iteration(records: list[dict]) -> dict[str, float]:
    """Median over runs of ms per iteration in each function and in the rest, all phases."""
    shares = {k: [] for k in (*FUNCTIONS, "rest", "total")}
    for r in records:
        its = max(sum(ph["iterations"] for ph in r["phases"]), 1)
        wall = sum(ph["wall"] for ph in r["phases"])
        spent = {k: sum(ph[k] for ph in r["phases"]) for k in FUNCTIONS}
        for k in FUNCTIONS:
            shares[k].append(1000 * spent[k] / its)
        shares["rest"].append(1000 * (wall - sum(spent.values())) / its)
        shares["total"].append(1000 * wall / its)
    return {k: statistics.median(v) for k, v in shares.items()}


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
    speed, breakdown = [], []
    for name in args.tasks:
        ours = [process(name, "ours") for _ in range(args.repeats)]
        naive_runs = [process(name, "naive") for _ in range(args.naive_repeats)]
        ipopt = statistics.median(r["ipopt"] for r in ours)
        whole = statistics.median(r["process"] for r in ours)
        naive_whole = statistics.median(r["process"] for r in naive_runs)
        naive_ipopt = statistics.median(r["ipopt"] for r in naive_runs)
        speed.append(f"| {name} | {ours[0]['iterations']} | {ipopt:.2f} | {whole:.2f} | {naive_runs[0]['iterations']} | "
                     f"{naive_ipopt:.1f} | {naive_whole:.1f} | {naive_whole / whole:.0f}x | "
                     f"{'yes' if ipopt < 1.0 else 'no'} |")
        print(speed[-1], flush=True)
        b, nb = per_iteration(ours), per_iteration(naive_runs)
        breakdown.append(f"| {name} | ours | " + " | ".join(f"{b[k]:.2f}" for k in (*FUNCTIONS, "rest", "total")) + " |")
        breakdown.append("| | naive | " + " | ".join(f"{nb[k]:.2f}" for k in (*FUNCTIONS, "rest", "total")) + " |")
        print(breakdown[-2], breakdown[-1], sep="\n", flush=True)

    growth = []
    for N in args.sizes:
        r = process("supine_to_standing", "ours", N=N, max_wall=args.max_wall)
        its = max(r["iterations"], 1)
        ms = 1000 * r["ipopt"] / its
        statuses = " + ".join(f"{ph['iterations']} ({ph['status']})" for ph in r["phases"])
        f_ms = 1000 * sum(sum(ph[k] for k in FUNCTIONS) for ph in r["phases"]) / its
        growth.append(f"| {N} | {statuses} | {r['ipopt']:.1f} | {ms:.1f} | {100 * ms / N:.2f} | "
                      f"{100 * f_ms / N:.2f} | {100 * (ms - f_ms) / N:.2f} | {r['success']} |")
        print(growth[-1], flush=True)

    command = (f"`python benchmarks/speed.py --repeats {args.repeats} --naive-repeats {args.naive_repeats} "
               f"--sizes {' '.join(map(str, args.sizes))} --max-wall {args.max_wall:g}`")
    text = "\n".join([
        "## Speed of one solve, and how it grows with N",
        "",
        f"{command} on {date.today()}; {machine()}. Pinocchio backend, PS+D, augmented, minimal.",
        "Ours: compiled per-piece derivatives from the warm cache. Naive: the same NLP inlined into one SX graph "
        "and given to `nlpsol(\"ipopt\")` with casadi's automatic derivatives (no generated code, no block "
        "structure). Whole process: a fresh interpreter that imports, builds and solves.",
        "",
        f"| task | iterations | Ipopt (s, median of {args.repeats}) | whole process (s) | naive iterations | "
        f"naive Ipopt (s) | naive whole process (s) | whole process, naive / ours | under 1 s |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
        *speed,
        "",
        "Milliseconds per Ipopt iteration (both phases), median over the runs above: each function evaluation "
        "(casadi's timers) and the rest (MUMPS factorisations and solves, Ipopt's own linear algebra).",
        "",
        "| task | build | f | g | grad f | jac g | hess L | rest | total |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
        *breakdown,
        "",
        f"supine_to_standing against N (Ipopt stopped after {args.max_wall:g} s): ms per iteration per 100 "
        "intervals stays flat when the cost of an iteration is linear in N.",
        "",
        "| N | iterations (status) per phase | Ipopt (s) | ms per iteration | per 100 intervals | of which functions | "
        "of which the rest | converged |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
        *growth,
    ])
    print(text)
    write_section("speed", text)
    return 0


if __name__ == "__main__":
    if "--one" in sys.argv:
        parser = argparse.ArgumentParser()
        parser.add_argument("--one", required=True)
        parser.add_argument("--impl", choices=("ours", "naive"), required=True)
        parser.add_argument("--N", type=int, default=100)
        parser.add_argument("--max-wall", type=float, default=None)
        a = parser.parse_args()
        print(json.dumps(one(a.one, a.impl, a.N, a.max_wall)))
        sys.exit(0)
    sys.exit(main())
