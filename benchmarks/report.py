"""REPORT.md and its figures, from the results of run.py."""
from __future__ import annotations

import math
from pathlib import Path

from command import SECTION as COMMAND_SECTION
from limits import SECTION as LIMITS_SECTION
from profiles import SECTION as PROFILES_SECTION
from replay_rate import SECTION as REPLAY_SECTION
from scaling import growth_exponent


#: sections that command.py, profiles.py and limits.py write into REPORT.md, kept when run.py rewrites it
KEPT_SECTIONS = (COMMAND_SECTION, PROFILES_SECTION, LIMITS_SECTION, REPLAY_SECTION)


def _s(x, digits=3):
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "-"
    return f"{x:.{digits}g}"


def _e(x):
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "-"
    return f"{x:.1e}"


def figures(results, folder: Path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    folder.mkdir(parents=True, exist_ok=True)
    rows = [r for r in results["rows"] if "plan_seconds" in r and math.isfinite(r.get("plan_seconds", math.nan))]
    tasks = list(dict.fromkeys(r["task"] for r in results["rows"]))
    methods = list(dict.fromkeys(r["method"] for r in rows))
    colors = {"stratplan": "tab:blue", "casadi": "tab:orange", "python-control": "tab:green"}
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.2))
    for ax, key, label in ((axes[0], "plan_seconds", "plan seconds (median)"),
                           (axes[1], "final_error", "replayed final error")):
        for j, m in enumerate(methods):
            xs, ys = [], []
            for i, t in enumerate(tasks):
                best = [r for r in rows if r["task"] == t and r["method"] == m]
                if best:
                    # the peer's finest grid (its most accurate row)
                    r = best[-1]
                    xs.append(i + (j - 1) * 0.25)
                    ys.append(max(r[key], 1e-17))
            ax.bar(xs, ys, width=0.25, color=colors.get(m), label=m)
        ax.set_yscale("log")
        ax.set_xticks(range(len(tasks)))
        ax.set_xticklabels(tasks, rotation=30, ha="right", fontsize=8)
        ax.set_ylabel(label)
        ax.grid(axis="y", alpha=0.3)
    axes[0].legend()
    fig.suptitle("stratplan and its peers on the same tasks (peers: finest grid run)")
    fig.tight_layout()
    fig.savefig(folder / "comparison.png", dpi=110)
    plt.close(fig)

    st = results["studies"]
    fig, axes = plt.subplots(1, 4, figsize=(16, 3.8))
    panels = (("segments", "segments", "hexapod ellipse"), ("order", "order", "hexapod straight, one pass"),
              ("inputs", "inputs", "free step-2 system"), ("groups", "groups", "walker, wave gait"))
    for ax, (study, key, title) in zip(axes, panels):
        xs = [r[key] for r in st[study]]
        ax.plot(xs, [r["plan_seconds"] for r in st[study]], "o-", label="plan")
        if study in ("inputs", "groups"):
            ax.plot(xs, [r["prep_seconds"] for r in st[study]], "s--", label="symbolic prep (once)")
        if study == "order":
            ax.plot(xs, [r["iterated_seconds"] for r in st[study]], "s--", label="iterated to 1e-10")
        if study == "segments":  # a line of slope 1 through the largest size, to read linearity against
            ys = [r["plan_seconds"] for r in st[study]]
            ax.plot(xs, [ys[-1] * x / xs[-1] for x in xs], ":", color="gray", label="linear")
        ax.set_xscale("log" if study != "order" else "linear")
        ax.set_yscale("log")
        ax.minorticks_off()
        ax.set_xticks(xs)
        ax.set_xticklabels([str(x) for x in xs], fontsize=7)
        ax.set_xlabel(key)
        ax.set_ylabel("seconds")
        ax.set_title(title, fontsize=9)
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(folder / "scaling.png", dpi=110)
    plt.close(fig)


def write(results, path: Path):
    folder = path.parent / "figures"
    figures(results, folder)
    rel = folder.relative_to(path.parent) if folder.is_relative_to(path.parent) else folder
    m = results["machine"]
    tg = results["targets"]
    rows, verdicts = results["rows"], results["verdicts"]
    sp = {r["task"]: r for r in rows if r["method"] == "stratplan"}
    L = []
    L.append("# stratplan benchmark report\n")
    L.append(f"Written by `python benchmarks/run.py{' --quick' if results['quick'] else ''}` in "
             f"{results['seconds']:.0f} s on {m['processor']} ({m['cpus']} CPUs), {m['platform']}; "
             f"Python {m['python']}, stratplan {m['stratplan']}, numpy {m['numpy']}, scipy {m['scipy']}, "
             f"sympy {m['sympy']}, casadi {m['casadi']}, python-control {m['python-control']}. "
             "Numbers are from this one run; rerun the script to refresh them.\n")

    # ---- verdict ---------------------------------------------------------------------------------
    fine = results["ellipse_fine"]
    met_all = [v for v in verdicts if v["met"]]
    failed = [r for r in rows if str(r.get("status", "")).startswith("failed") or r.get("status") == "not installed"]
    L.append("## Verdict\n")
    missed = ", ".join("{} vs {} ({})".format(v["task"], v["peer"], v["grid"]) for v in verdicts if not v["met"])
    L.append(f"- Against every peer row (each task, each grid): stratplan at least {tg['speedup']:g} times faster "
             "(10 times on the trailer tasks) "
             f"and with a replayed final error no larger: **{len(met_all)} of {len(verdicts)} rows met**"
             + (f"; not met: {missed}" if missed else "") + ".")
    if failed:
        listing = "; ".join("{} {}: {}".format(r["task"], r["method"], r.get("status")) for r in failed)
        L.append(f"- Peer runs that failed or are missing (counted as met when stratplan reached its goal): {listing}.")
    far = results.get("far_goals", [])
    if far:
        from scaling import FAR_GOAL_SECONDS, FAR_GOAL_TOL

        ok = [r for r in far if r["converged"] and r["final_error"] <= FAR_GOAL_TOL and r["plan_seconds"] < FAR_GOAL_SECONDS]
        slow = ", ".join(f"{r['case']} ({r['plan_seconds']:.2f} s)" for r in far if r not in ok)
        L.append(f"- Far goals with nothing but the goal (the table below): **{len(ok)} of {len(far)}** reached "
                 f"{FAR_GOAL_TOL:g}, replayed independently, in under {FAR_GOAL_SECONDS:g} s of planning"
                 + (f"; not: {slow}" if slow else "") + ".")
    if results.get("polish"):
        pol = results["polish"]
        L.append(f"- `--optimize effort` against CasADi's cold start (its own table below): **{sum(r['met'] for r in pol)} "
                 f"of {len(pol)} rows met**.")
    L.append(f"- Hexapod ellipse in 40 segments planned in **{fine['plan_seconds']:.3f} s** once loaded "
             f"(target {tg['ellipse_fine_seconds']} s), final error {_e(fine['final_error'])}, {fine['moves']} moves.")
    seg = results["studies"]["segments"]
    p_seg = growth_exponent([r["segments"] for r in seg], [r["plan_seconds"] for r in seg])
    grp = results["studies"]["groups"]
    p_grp = growth_exponent([r["groups"] for r in grp], [r["plan_seconds"] for r in grp])
    p_grp_prep = growth_exponent([r["groups"] for r in grp], [r["prep_seconds"] for r in grp])
    seg_verdict = ("at most linear (a fixed cost per plan is spread over more segments)" if p_seg <= 1.15
                   else "FASTER than linear")
    L.append(f"- Planning time against segments grows like segments^{p_seg:.2f}: {seg_verdict}; against leg groups "
             f"like groups^{p_grp:.2f} for planning and groups^{p_grp_prep:.2f} for the one-time symbolic "
             "preparation: polynomial (fitted slopes of log time against log size).")
    L.append("- The symbolic preparation is cached on disk: the column *prep cached* is what a second run of the "
             "CLI pays (compiling the numeric functions, not cached), against *prep* for the first run.\n")

    if far:
        L.append("## Far goals with the defaults\n")
        L.append("Only the goal is given (the trailer is the file a new user writes, with no limits); "
                 "*plan s* is the median of three plans once the robot is loaded and prepared, *error* the "
                 "independent replay's distance to the goal, *trial passes* every pass planned and replayed, "
                 "kept or thrown away.\n")
        L.append("| case | robot | plan s | error | converged | moves | kept passes | trial passes |")
        L.append("|---|---|---:|---:|---|---:|---:|---:|")
        for r in far:
            L.append(f"| {r['case']} | {r['robot']} | {_s(r['plan_seconds'])} | {_e(r['final_error'])} | "
                     f"{'yes' if r['converged'] else 'no'} | {r['moves']} | {r['passes']} | {r['trial_passes']} |")
        L.append("")

    polish = results.get("polish", [])
    if polish:
        from polish_study import EFFORT_RATIO_TARGET

        L.append("## Effort polish (`--optimize effort`)\n")
        met = sum(r["met"] for r in polish)
        L.append(f"stratplan's plan at the default tol, then polished (`stratplan.planning.polish`); CasADi + IPOPT "
                 "from its own cold start solves the same problem (the plan's mode schedule and total time, the goal "
                 "as the only target, the same number of RK4 intervals). Both are replayed by the common replay. "
                 f"Targets: the polish within {EFFORT_RATIO_TARGET:g} times CasADi's effort, its replayed error within "
                 "tol, plan + polish faster than CasADi's build + solve, and a result where CasADi's cold start "
                 f"fails: **{met} of {len(polish)} rows met**. *polish s* and *CasADi s* are medians of three.\n")
        L.append("| task | plan s | polish s | effort before | effort | error | CasADi s | CasADi effort | CasADi error "
                 "| ratio | met |")
        L.append("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|")
        for r in polish:
            c = r["casadi"]
            ok = c["status"] == "ok"
            L.append(f"| {r['task']} | {_s(r['plan_seconds'])} | {_s(r['polish_seconds'])} | {_s(r['effort_before'])} | "
                     f"{_s(r['effort'])}{'' if r['kept'] else ' (not kept: ' + r['reason'] + ')'} | "
                     f"{_e(r['final_error'])} | {_s(r['casadi_seconds']) if ok else c['status']} | "
                     f"{_s(c.get('effort')) if ok else ''} | {_e(c.get('final_error')) if ok else ''} | "
                     f"{_s(r['effort_ratio']) if ok else ''} | {'yes' if r['met'] else 'NO'} |")
        L.append("")

    # ---- comparison --------------------------------------------------------------------------------
    L.append("## Shared tasks\n")
    L.append(f"stratplan is asked for a final error of {tg['tol']:g} (`tol`); each peer solves a minimum-effort "
             "problem with an exact terminal constraint over the same total time, from the same start, "
             "through the same segment targets. *plan s* is the median wall time of several runs (at least "
             "3 to 9, and calls that take milliseconds are repeated until they have run half a second) from an "
             "already loaded robot (for CasADi: `Opti.solve()` alone, the NLP built beforehand and reported as "
             "*build s*; for python-control: `solve_ocp`). *final error* is the distance to the goal after "
             "the controls are replayed by one common replay (DOP853, rtol 1e-12, atol 1e-13, on the fields "
             f"of the robot file); errors below {tg['replay_floor']:g} are at the replay's resolution and the "
             "verdict counts them as equal. *effort* is "
             "the integral of |u|^2 over the plan; *moves* counts the pieces of constant (or, for "
             "python-control, linear) input.\n")
    L.append("| task | method | grid | plan s | speed-up | final error | moves | effort | prep s (cached) |")
    L.append("|---|---|---|---:|---:|---:|---:|---:|---:|")
    vmap = {(v["task"], v["peer"], v["grid"]): v for v in verdicts}
    for r in rows:
        if r["method"] == "stratplan":
            extra = f"{_s(r['prep_seconds'])} ({_s(r['prep_cached_seconds'])})"
            speed = ""
        else:
            v = vmap.get((r["task"], r["method"], r.get("grid", "")))
            speed = f"{v['speedup']:.0f}x" if v and math.isfinite(v["speedup"]) else ""
            extra = f"build {_s(r.get('build_seconds'))}" if r.get("build_seconds") is not None else ""
        status = "" if r.get("status", "ok") == "ok" else f" ({r.get('status')})"
        L.append(f"| {r['task']} | {r['method']}{status} | {r.get('grid', '')} | {_s(r.get('plan_seconds'))} | {speed} | "
                 f"{_e(r.get('final_error'))} | {r.get('moves', '')} | {_s(r.get('effort'))} | {extra} |")
    L.append(f"\n![comparison]({rel}/comparison.png)\n")

    # ---- where a peer wins ----------------------------------------------------------------------------
    L.append("## Where a peer wins\n")
    ratios = []
    for r in rows:
        if r["method"] != "stratplan" and math.isfinite(r.get("effort", math.nan)) and r["task"] in sp:
            ratios.append((sp[r["task"]]["effort"] / max(r["effort"], 1e-300), r))
    if ratios:
        lo, hi = min(x for x, _ in ratios), max(x for x, _ in ratios)
        L.append(f"**Control effort.** Every peer minimises the integral of |u|^2 and stratplan's planner does not: "
                 f"its moves use {lo:.1f} to {hi:.0f} times the peers' effort over the same time. The moves are "
                 "bang-bang commutator sequences (X, Y, -X, -Y realises [X, Y] to leading order) with "
                 "minimum-norm fictitious inputs, the paper's construction, which is exact rather than "
                 "economical. `--optimize effort` closes that gap from stratplan's side (the polish table "
                 "above): the exact plan is the optimiser's starting point.\n")
    L.append("**Smoothness and continuous inputs.** The peers give inputs on a grid (python-control: continuous, "
             "piecewise linear) with all inputs at once; stratplan's moves drive one input at a time, "
             "piecewise constant or, with `--profile smooth`, continuous with zero slope at both ends of each "
             "move. Only the polish drives several inputs together.\n")
    L.append("**Free timing.** CasADi chooses the phase durations; stratplan's moves last `move_duration` or "
             "as long as the input limits require (state limits, input limits and tubes are honoured by both; "
             "the car needs a steering limit |phi| <= 1.2 for IPOPT's cold start to converge at all).\n")
    L.append("**Accuracy on polynomial systems.** On the chained form (polynomial fields of low degree) RK4 with "
             "constant inputs is exact, so CasADi's replayed error is at round-off too; the comparison of "
             "errors there is a tie at the replay's resolution.\n")

    L.append("## How the peers are set up\n")
    L.append("**CasADi** (`benchmarks/peers.py`): `Opti` with IPOPT (tol and constraint tolerance 1e-12, at most 3000 "
             "iterations), direct multiple shooting with one RK4 step per interval and the inputs constant on it, "
             "the grid given in intervals per unit of time (stratplan's moves last one unit each). Stratified "
             "robots: stratplan's sequence of strata, consecutive moves on one stratum merged into a phase, is the "
             "mode schedule; each phase has its stratum's inputs and a free duration within [1/4, 4] times "
             "stratplan's, the durations of a segment sum to stratplan's, the state is continuous across phases, "
             "and each phase begins with its stratum's contacts at 0. The initial guess is the straight line "
             "between the segment targets for the states and small random inputs (the same seed every time); "
             "nothing of stratplan's solution is given to it. Its time is `Opti.solve()` on an NLP already built "
             "(building it is left out, and the first solve, which also generates the solver's derivatives, "
             "falls out of the median of the repeats), which is how a planner reusing one NLP for many queries "
             "would run it.\n")
    L.append("**python-control** `solve_ocp` on the one-stratum tasks: collocation with SLSQP (at most 300 "
             "iterations), the quadratic cost on the inputs, the terminal state as an equality constraint, the "
             "inputs on the time points and linear in between (how they are replayed). Its default shooting "
             "method did not converge on the unicycle in our trials, and the trapezoidal collocation on a "
             "coarse grid is what limits its accuracy; a finer grid costs seconds to tens of seconds per solve "
             "(20 intervals in the full run). A user tuning it further may do better; these are the settings a "
             "first attempt from its documentation gives.\n")

    # ---- scaling --------------------------------------------------------------------------------------
    st = results["studies"]
    L.append("## Scaling\n")
    L.append(f"![scaling]({rel}/scaling.png)\n")
    L.append(f"**Segments** (hexapod ellipse, each segment planned from where the last ended, iterated to the "
             f"task's tol): time ~ segments^{p_seg:.2f}.\n")
    L.append("| segments | plan s | passes | moves | final error |")
    L.append("|---:|---:|---:|---:|---:|")
    for r in seg:
        L.append(f"| {r['segments']} | {_s(r['plan_seconds'])} | {r['passes']} | {r['moves']} | {_e(r['final_error'])} |")
    L.append("\nEach segment costs the same work: one spectral integration of the P. Hall coordinates on 17 "
             "Chebyshev nodes, the moves, and their replay; the number of passes per segment stays at two "
             "(shorter segments are better approximated, so the correction converges in the same count), "
             "hence linear.\n")
    L.append("**Order** (hexapod straight in one segment): one pass, and iterated to 1e-10.\n")
    L.append("| order | one pass s | one-pass error | moves | iterated s | iterated error | iterated moves |")
    L.append("|---:|---:|---:|---:|---:|---:|---:|")
    for r in st["order"]:
        L.append(f"| {r['order']} | {_s(r['plan_seconds'])} | {_e(r['final_error'])} | {r['moves']} | "
                 f"{_s(r['iterated_seconds'])} | {_e(r['iterated_error'])} | {r['iterated_moves']} |")
    o = st["order"]
    cheapest = min(o, key=lambda r: r["iterated_seconds"])
    L.append(f"\nFrom order {o[0]['order']} to {o[-1]['order']} one pass costs {o[-1]['plan_seconds'] / o[0]['plan_seconds']:.1f} "
             f"times more and its error falls {o[0]['final_error'] / o[-1]['final_error']:.0f}-fold. A higher order "
             "integrates more P. Hall coordinates (2, 3, 5, 8, 14 for two generators: Witt's formula) and "
             "realises more of them by commutator words, whose length doubles with each degree (moves "
             f"{o[0]['moves']} -> {o[-1]['moves']}); the graded correction multiplies group elements in a tensor "
             "algebra with 2^k words at level k. "
             + ("Fixed per-pass work dominates at these sizes, so the time grows more slowly than the moves. "
                if o[-1]["plan_seconds"] / o[0]["plan_seconds"] < 0.5 * o[-1]["moves"] / o[0]["moves"] else
                "The time grows about as fast as the number of moves. ")
             + f"Iterated to 1e-10 the cheapest order here is {cheapest['order']}.\n")
    p_in = growth_exponent([r["inputs"] for r in st["inputs"]], [r["plan_seconds"] for r in st["inputs"]])
    L.append(f"**Inputs** (free step-2 system x_j' = u_j, z_ij' = x_i u_j, n = m + m(m-1)/2, one pass is exact): "
             f"time ~ m^{p_in:.2f}.\n")
    L.append("| inputs m | states n | plan s | symbolic prep s | moves | final error |")
    L.append("|---:|---:|---:|---:|---:|---:|")
    for r in st["inputs"]:
        L.append(f"| {r['inputs']} | {r['states']} | {_s(r['plan_seconds'])} | {_s(r['prep_seconds'])} | {r['moves']} | "
                 f"{_e(r['final_error'])} |")
    L.append("\nThe extended system has m + m(m-1)/2 fields; the moves realise one commutator per bracket "
             "(four moves each), so moves grow like m^2, and the tensor algebra used by the graded correction "
             "has m^2 words at level 2.\n")
    L.append(f"**Leg groups** (a walker whose G groups swing one at a time, from a leg template; n = 3 + 2G, "
             f"1 + G strata): planning ~ G^{p_grp:.2f}, symbolic preparation ~ G^{p_grp_prep:.2f}.\n")
    L.append("| groups G | states n | plan s | symbolic prep s | moves | final error |")
    L.append("|---:|---:|---:|---:|---:|---:|")
    for r in grp:
        L.append(f"| {r['groups']} | {r['states']} | {_s(r['plan_seconds'])} | {_s(r['prep_seconds'])} | {r['moves']} | "
                 f"{_e(r['final_error'])} |")
    L.append("\nThe plan visits the G + 1 strata with at most one group lifted (a leg template builds only "
             "those, not all 2^G contact sets). Each has about G inputs, so the one-time preparation computes "
             "about G^2 / 2 order-2 brackets per stratum, G^3 / 2 in all (most are zero or repeat others, "
             "which is cheap to find), and compiles the fields. After merging equal fields and dropping "
             "vanishing ones the extended system has 3G + 2 fields, so each pass solves an n x (3G + 2) system "
             "at every Chebyshev node; the free nilpotent algebras have about G^2 / 2 elements per stratum, "
             "but only the coordinates that receive input, and those driven from them, are non-zero, and the "
             "Ad steps skip the zero ones. Moves grow like G and so does their replay. Both costs are "
             "polynomial in G.\n")
    L.append("## How to read and rerun\n")
    L.append("`pip install -e '.[bench]'` then `python benchmarks/run.py --quick --json out.json` (under ten "
             "minutes on two cores) or without `--quick` for finer peer grids and larger sizes. The code: "
             "`benchmarks/common.py` (tasks, the common replay, effort), `benchmarks/peers.py` (the CasADi and "
             "python-control formulations), `benchmarks/scaling.py` (the studies), `benchmarks/report.py` "
             "(this file). `python benchmarks/command.py` (about five minutes) measures whole commands and "
             "`python benchmarks/profiles.py` the smooth profile on every library task, `python benchmarks/limits.py` "
             "goals at a steering limit or a leg's, `python benchmarks/replay_rate.py` the replay's moves per "
             "second on long plans; each rewrites only its own section, which a run of run.py keeps.\n")
    path.write_text(keep_sections("\n".join(L) + "\n", path.read_text() if path.exists() else ""))


def keep_sections(text: str, old: str) -> str:
    """The new report ``text`` with the :data:`KEPT_SECTIONS` of the ``old`` one appended as they were."""
    for heading in KEPT_SECTIONS:
        if heading in old:
            start = old.index(heading)
            end = old.find("\n## ", start + len(heading))
            kept = old[start:] if end < 0 else old[start:end + 1]
            text = text.rstrip("\n") + "\n\n" + kept.rstrip("\n") + "\n"
    return text
