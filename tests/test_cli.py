"""The command line: outputs, exit codes, and one-line errors without tracebacks."""
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from conftest import assert_replays, replayed_error, walker_text

ROOT = Path(__file__).resolve().parents[1]


def run(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "stratplan.cli.main", *map(str, args)],
                          capture_output=True, text=True, cwd=cwd or ROOT, timeout=300)


def test_plan_writes_every_output_and_replays(tmp_path):
    out = tmp_path / "hex"
    p = run("plan", "robots/hexapod.yaml", "--task", "straight", "--out", out)
    assert p.returncode == 0, p.stderr
    assert {f.name for f in out.iterdir()} == {"controls.csv", "trajectory.csv", "summary.json", "path.png",
                                              "states.png", "gait.png", "convergence.png"}
    header = (out / "controls.csv").read_text().splitlines()[0]
    assert header == "segment,move,stratum,t_start,duration,profile,u1,u2,u4,u3"
    traj = (out / "trajectory.csv").read_text().splitlines()
    assert traj[0] == "t,segment,stratum,x,y,theta,phi1,phi2,h1,h2" and len(traj) > 100
    final, err, summary = replayed_error(out, ROOT / "robots/hexapod.yaml", task="straight")
    assert summary["converged"] and err < 1e-6
    np.testing.assert_allclose(final, list(summary["final_state"].values()), atol=1e-9)
    assert set(summary["seconds"]) == {"analysis", "planning", "replay"}


def test_plan_default_output_folder_and_determinism(tmp_path):
    for _ in range(2):
        p = run("plan", ROOT / "robots/heisenberg.yaml", "--task", "corner", cwd=tmp_path)
        assert p.returncode == 0, p.stderr
    folder = tmp_path / "outputs" / "heisenberg" / "corner"
    first = {f: (folder / f).read_bytes() for f in ("controls.csv", "trajectory.csv", "path.png")}
    p = run("plan", ROOT / "robots/heisenberg.yaml", "--task", "corner", "--out", tmp_path / "again")
    for f, data in first.items():
        assert (tmp_path / "again" / f).read_bytes() == data


def test_plan_with_explicit_goal_start_path_and_params(tmp_path):
    p = run("plan", "robots/hexapod.yaml", "--start", "x=0.1", "--goal", "x=0.5,y=-0.2,theta=pi/8",
            "--param", "l=0.7", "--out", tmp_path / "a")
    assert p.returncode == 0, p.stderr
    s = json.loads((tmp_path / "a" / "summary.json").read_text())
    assert s["task"] == "custom" and s["start"]["x"] == 0.1 and s["parameters"]["l"] == 0.7
    _, err, _ = replayed_error(tmp_path / "a", ROOT / "robots/hexapod.yaml", {"l": 0.7}, start={"x": 0.1},
                               goal={"x": 0.5, "y": -0.2, "theta": "pi/8"})
    assert err < 1e-6
    p = run("plan", "robots/unicycle.yaml", "--path", "x=sin(pi*t),y=atan2(t, 1)", "--segments", "3",
            "--out", tmp_path / "b")
    assert p.returncode == 0, p.stderr
    _, err, _ = replayed_error(tmp_path / "b", ROOT / "robots/unicycle.yaml", path={"x": "sin(pi*t)", "y": "atan2(t, 1)"})
    assert err < 1e-6


def test_not_converged_exits_1_and_still_writes(tmp_path):
    p = run("plan", "robots/unicycle.yaml", "--goal", "y=1", "--iterations", "1", "--fixed-segments",
            "--out", tmp_path)
    assert p.returncode == 1
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["converged"] is False and s["iterations"] == 1


SLOW_WALKER = walker_text([f"L{i}" for i in range(6)], [1, -1, 1, -1, 1, -1],
                          '{x: "0.610*sin(theta)", y: "0.633*cos(theta)*sin(phi)", theta: "side*0.539 + 0.3*phi", '
                          'phi: 1}', 3)


def test_a_check_that_runs_out_of_time_says_it_is_undecided(tmp_path):
    """(stop 36, random walkers) Six legs whose stance fields never span y: the check closes each of
    the 42 strata up to degree 15 (the state dimension) and ran past two minutes without a word. It
    now stops at --time-limit (default 60 s), prints the strata closed so far and UNDECIDED (exit 1,
    not a verdict), and keeps no memo of it: a rerun checks again."""
    import time

    robot = tmp_path / "slow.yaml"
    robot.write_text(SLOW_WALKER)
    started = time.perf_counter()
    p = run("check-controllability", robot, "--time-limit", "2")
    assert time.perf_counter() - started < 30
    assert p.returncode == 1 and "UNDECIDED: the time limit ran out closing down_all" in p.stdout, p.stdout
    assert "raise --time-limit, or give a lower --depth" in p.stdout and not p.stderr.strip(), p.stderr
    p = run("check-controllability", robot, "--time-limit", "2", "--json")
    rep = json.loads(p.stdout)
    assert p.returncode == 1 and rep["controllable"] is False and rep["stopped"].startswith("the time limit ran out")
    p = run("check-controllability", robot, "--depth", "2", "--time-limit", "120")  # decided: a memo
    assert p.returncode == 1 and "NOT controllable" in p.stdout and "UNDECIDED" not in p.stdout, p.stdout


def test_check_commands_exit_codes(tmp_path):
    p = run("check-controllability", "robots/hexapod.yaml")
    assert p.returncode == 0 and "controllable" in p.stdout and "S12" in p.stdout
    p = run("check-controllability", "robots/hexapod.yaml", "--param", "l=0", "--json")
    assert p.returncode == 1
    rep = json.loads(p.stdout)
    assert rep["controllable"] is False and sorted(rep["missing"]) == ["theta", "y"]
    p = run("check-decoupling", "robots/hexapod.yaml")
    assert p.returncode == 0 and "decoupled" in p.stdout and "merged S1.u1 = S12.u1" in p.stdout
    variant = tmp_path / "v.yaml"
    variant.write_text((ROOT / "robots/hexapod.yaml").read_text().replace("u2: {phi2: 1}", "u2: {phi2: cos(theta)}"))
    p = run("check-decoupling", variant)
    assert p.returncode == 1 and "[S12.u1, S1.u2]" in p.stdout and "sin(theta)" in p.stdout


BAD_ARGS = [
    (["plan", "robots/hexapod.yaml", "--task", "nope"], "unknown task 'nope'"),
    (["plan", "robots/hexapod.yaml"], "give --task (its tasks: straight, ellipse, ellipse_fine, ellipse_rotating)"),
    (["plan", "robots/hexapod.yaml", "--goal", "q=1"], "'q' is not a state coordinate"),
    (["plan", "robots/hexapod.yaml", "--goal", "x"], "not of the form name=value"),
    (["plan", "robots/hexapod.yaml", "--goal", "x=__import__('os')"], "not allowed"),
    (["plan", "robots/hexapod.yaml", "--goal", "x=1", "--segments", "0"], "--segments"),
    (["plan", "robots/hexapod.yaml", "--goal", "x=1", "--order", "0"], "--order"),
    (["plan", "robots/hexapod.yaml", "--goal", "x=1", "--param", "zz=1"], "unknown parameter 'zz'"),
    (["plan", "robots/hexapod.yaml", "--goal", "x=1", "--param", "l=abc"], "--param l"),
    (["plan", "robots/hexapod.yaml", "--goal", "x=1", "--switching", "often"], "--switching must be"),
    (["plan", "robots/hexapod.yaml", "--goal", "x=1", "--clearance", "-1"], "--clearance"),
    (["plan", "robots/hexapod.yaml", "--goal", "x=1", "--start", "h1=0.1,h2=0.1"], "no stratum"),
    (["plan", "robots/nope.yaml", "--goal", "x=1"], "no such file"),
    (["check-controllability", "robots/hexapod.yaml", "--at", "x=1,x=2"], "given twice"),
    (["plan", "robots/hexapod.yaml", "--bogus"], "No such option"),
    (["plan", "robots/hexapod.yaml", "--task", "straight", "--plots", "path,gaits"], "no plot named 'gaits'"),
    (["plan", "robots/hexapod.yaml", "--task", "straight", "--plots", "path", "--no-plots"], "not both"),
    (["batch", "jobs.csv", "--plots", "all"], "no plot named 'all'"),
    (["plan", "robots/hexapod.yaml", "--goal", "y=0.2", "--goal", "y=0.3"], "'y' is given twice"),
    (["plan", "robots/car.yaml", "--limit", "phi=-1:1", "--limit", "phi=-2:2"], "'phi' is given twice"),
]


@pytest.mark.parametrize("args, message", BAD_ARGS)
def test_bad_arguments_give_one_line_and_exit_2(args, message):
    p = run(*args)
    assert p.returncode == 2, (p.stdout, p.stderr)
    assert message in p.stderr and "Traceback" not in p.stderr
    assert len(p.stderr.strip().splitlines()) == 1


def test_a_file_of_one_task_plans_it_without_task(tmp_path):
    """(stop 42) A file written with one task asked for ``--task`` all the same; it now plans that
    task, says so, and writes into outputs/<robot>/<task> as ``--task`` would (from the folder it
    runs in). With several tasks, or a goal given, nothing is picked."""
    robot = tmp_path / "one.yaml"
    robot.write_text("name: one\nstate: [x, y, z]\nstrata:\n  - name: s\n    fields:\n"
                     "      a: [1, 0, -y]\n      b: [0, 1, x]\ntasks:\n  lift: {goal: {z: 0.5}}\n")
    p = run("plan", robot, "--no-plots", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    assert "note: planning the file's only task, 'lift' (--task lift)" in p.stdout
    out = tmp_path / "outputs" / "one" / "lift"
    assert json.loads((out / "summary.json").read_text())["task"] == "lift"
    assert replayed_error(out, robot, task="lift")[1] < 1e-12  # nilpotent: exact
    p = run("plan", robot, "--goal", "x=0.5", "--no-plots", "--out", tmp_path / "goal", cwd=tmp_path)
    assert p.returncode == 0 and "only task" not in p.stdout
    assert abs(json.loads((tmp_path / "goal" / "summary.json").read_text())["goal"]["z"]) < 1e-12


def test_an_option_of_pairs_given_twice_keeps_both(tmp_path):
    """(stop 31) ``--limit phi1=... --limit phi2=...`` kept the last limit alone, without a word: the
    hexapod then swung leg 1 past its bound freely (60 moves, summary.json without phi1's limit).
    Every k=v,... option now adds up over its repeats."""
    p = run("plan", "robots/hexapod.yaml", "--goal", "x=0.1", "--goal", "phi1=0.2", "--limit", "phi1=-0.2:0.2",
            "--limit", "phi2=-0.2:0.2", "--tol", "1e-9", "--no-plots", "--quiet", "--out", tmp_path)
    assert p.returncode == 0, p.stderr
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["limits"] == {"phi1": [-0.2, 0.2], "phi2": [-0.2, 0.2]}
    goal = {"x": 0.1, "phi1": 0.2}
    assert all(abs(summary["goal"][k] - v) < 1e-12 for k, v in goal.items())
    assert replayed_error(tmp_path, ROOT / "robots/hexapod.yaml", goal=goal)[1] < 1e-9


def test_plan_writes_only_the_plots_named(tmp_path):
    p = run("plan", "robots/hexapod.yaml", "--task", "straight", "--plots", "gait, path", "--quiet", "--out", tmp_path)
    assert p.returncode == 0, p.stderr
    assert {f.name for f in tmp_path.iterdir()} == {"controls.csv", "trajectory.csv", "summary.json", "path.png",
                                                   "gait.png"}
    assert replayed_error(tmp_path, ROOT / "robots/hexapod.yaml", task="straight")[1] < 1e-6  # the task's tol


def test_a_plot_asked_for_by_name_and_not_drawn_is_explained(tmp_path):
    p = run("plan", "robots/unicycle.yaml", "--task", "parallel_park", "--plots", "gait,path", "--out", tmp_path)
    assert p.returncode == 0 and "note: no gait.png: the robot has no contacts" in p.stdout
    assert (tmp_path / "path.png").exists() and not (tmp_path / "gait.png").exists()
    p = run("plan", "robots/unicycle.yaml", "--task", "parallel_park", "--out", tmp_path / "all")
    assert p.returncode == 0 and "no gait.png" not in p.stdout  # not asked for by name: nothing to explain


def test_order_too_low_to_span_is_refused(tmp_path):
    p = run("plan", "robots/heisenberg.yaml", "--goal", "x3=1", "--order", "1", "--out", tmp_path)
    assert p.returncode == 2 and "loses rank" in p.stderr and "x3" in p.stderr
    assert not any(tmp_path.iterdir())


def test_animate_info_and_json(tmp_path):
    p = run("plan", "robots/hexapod.yaml", "--goal", "x=0.3", "--animate", "--out", tmp_path)
    assert p.returncode == 0, p.stderr
    gif = (tmp_path / "animation.gif").read_bytes()
    assert gif[:6] in (b"GIF89a", b"GIF87a") and len(gif) > 10000
    assert (tmp_path / "gait.png").read_bytes()[:4] == b"\x89PNG"
    p = run("info", "robots/hexapod.yaml", "--json")
    info = json.loads(p.stdout)
    s12 = next(s for s in info["strata"] if s["name"] == "S12")
    assert [e["element"] for e in s12["hall_elements"]] == ["u1", "u2", "[u1,u2]"]
    assert s12["hall_elements"][2]["field"][:2] == ["-sin(theta)", "cos(theta)"]
    p = run("info", "robots/octopod.yaml")
    assert p.returncode == 0 and "strata: 37\n" in p.stdout and "up_L1_L2:" in p.stdout
    p = run("check-decoupling", "robots/coupled_walker.yaml", "--json")
    assert p.returncode == 1 and json.loads(p.stdout)["couplings"][0]["bracket"][2] == "1"


def test_progress_bar_for_a_tracking_plan(monkeypatch, capsys):
    """The bar is drawn on a terminal only: here stderr is a pipe, so via the API's callback."""
    import io

    from stratplan import load_robot, plan
    from stratplan.batch import terminal_progress

    class Tty(io.StringIO):
        def isatty(self):
            return True

    stream = Tty()
    result = plan(load_robot(ROOT / "robots/heisenberg.yaml"), "circle", progress=terminal_progress(stream, "segments"))
    assert assert_replays(result, ROOT / "robots/heisenberg.yaml", task="circle") < 1e-6
    assert "8/8 segments" in stream.getvalue() and stream.getvalue().endswith("\n")
    assert terminal_progress(io.StringIO()) is None


def test_running_out_of_memory_is_a_request_too_large_not_a_bug(monkeypatch, capsys, tmp_path):
    """A MemoryError (a 16-leg template's check asked numpy for 43 GB) said "internal error: a bug,
    please report it"; it is a request too large for the machine: exit 2, one line, what to lower."""
    import stratplan.cli.main as cli_main
    import stratplan.planning.planner as planner

    def huge(*a, **kw):
        raise MemoryError

    monkeypatch.setattr(planner, "plan", huge)
    monkeypatch.delenv("STRATPLAN_DEBUG", raising=False)
    with pytest.raises(SystemExit) as exc:
        cli_main.main(["plan", str(ROOT / "robots/unicycle.yaml"), "--goal", "y=1", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert exc.value.code == 2 and err.startswith("stratplan: error: out of memory") and len(err.splitlines()) == 1
    assert "lower --order" in err and not (tmp_path / "o").exists()


def test_an_internal_error_is_one_line_and_exit_3(monkeypatch, capsys):
    """A bug (not bad input) ends with exit 3 and one line; STRATPLAN_DEBUG=1 shows the traceback."""
    import stratplan.cli.main as cli_main
    import stratplan.planning.planner as planner

    def broken(*a, **kw):
        raise RuntimeError("planted")

    monkeypatch.setattr(planner, "plan", broken)  # the command imports it when it runs
    monkeypatch.delenv("STRATPLAN_DEBUG", raising=False)
    with pytest.raises(SystemExit) as exc:
        cli_main.main(["plan", str(ROOT / "robots/unicycle.yaml"), "--goal", "y=1"])
    err = capsys.readouterr().err
    assert exc.value.code == 3 and "internal error: RuntimeError: planted" in err and len(err.splitlines()) == 1
    monkeypatch.setenv("STRATPLAN_DEBUG", "1")
    with pytest.raises(RuntimeError, match="planted"):
        cli_main.main(["plan", str(ROOT / "robots/unicycle.yaml"), "--goal", "y=1"])


def test_ctrl_c_once_the_command_has_finished_is_ignored():
    """(stop 25) A Ctrl-C that came after the command had finished, while the interpreter exited,
    printed "Exception ignored in: <module 'threading'> ... KeyboardInterrupt" after a batch that had
    succeeded. The process's own command now ignores Ctrl-C once its work is done (or stopped);
    main() called with arguments (a notebook, these tests) leaves the caller's handler alone."""
    import signal

    import stratplan.cli.main as cli_main

    code = ("import signal, sys\nfrom stratplan.cli.main import main\nsys.argv = ['stratplan', '--version']\n"
            "try:\n    main()\nfinally:\n    print(signal.getsignal(signal.SIGINT) is signal.SIG_IGN)\n")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0 and p.stdout.splitlines()[-1] == "True", p.stderr
    handler = signal.getsignal(signal.SIGINT)
    with pytest.raises(SystemExit):
        cli_main.main(["--version"])
    assert signal.getsignal(signal.SIGINT) is handler


def test_batch_on_dask_from_the_command_line(tmp_path, capsys):
    pytest.importorskip("dask.distributed")
    from dask.distributed import LocalCluster

    from stratplan.cli.main import main

    (tmp_path / "robots").mkdir()
    (tmp_path / "robots" / "unicycle.yaml").write_text((ROOT / "robots/unicycle.yaml").read_text())
    jobs = tmp_path / "jobs.csv"
    jobs.write_text('id,robot,goal\na,robots/unicycle.yaml,"x=0.2,y=0.3"\nb,robots/unicycle.yaml,y=0.4\n')
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None) as cluster:
        with pytest.raises(SystemExit) as exc:
            main(["batch", str(jobs), "--out", str(tmp_path / "s"), "--no-plots", "--dask-scheduler",
                  cluster.scheduler_address])
    assert exc.value.code == 0, capsys.readouterr()
    with pytest.raises(SystemExit) as exc:
        main(["batch", str(jobs), "--out", str(tmp_path / "l"), "--no-plots", "--dask-local", "--jobs", "1"])
    assert exc.value.code == 0, capsys.readouterr()
    for folder in ("s", "l"):
        _, err, _ = replayed_error(tmp_path / folder / "b", tmp_path / "robots" / "unicycle.yaml", goal={"y": 0.4})
        assert err < 1e-6
    with pytest.raises(SystemExit) as exc:
        main(["batch", str(jobs), "--out", str(tmp_path / "x"), "--dask-scheduler", "tcp://127.0.0.1:9"])
    assert exc.value.code == 2 and "cannot reach the Dask scheduler" in capsys.readouterr().err


def test_the_command_list_reads_whole():
    p = run("--help")
    listing = p.stdout.split("Commands:", 1)[1]
    assert p.returncode == 0 and "..." not in listing and "the P." not in listing
    assert len([line for line in listing.splitlines() if line.strip()]) == 6
