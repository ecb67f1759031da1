"""Batch planning: failures recorded, others replayed within tolerance, resumable, and on Dask."""
import csv
import subprocess
import sys
from pathlib import Path

import pytest
from stratplan.batch import DaskExecutor, read_jobs, run_batch
from stratplan.errors import UsageError

from conftest import replayed_error

ROOT = Path(__file__).resolve().parents[1]


def jobs_file(tmp_path):
    (tmp_path / "broken.yaml").write_text("name: broken\nstate: [x]\nstrata: [\n")
    text = """id,robot,task,start,goal,path,param,segments,order
hex,robots/hexapod.yaml,straight,,,,,,
uni,robots/unicycle.yaml,,,"x=0.2,y=0.4",,,,
heis_l,robots/heisenberg.yaml,,"x1=0.1","x3=0.5",,,,3
broken,broken.yaml,,,x=1,,,,
wave,robots/hexapod.yaml,,,,"x=0.5*sin(pi*t),y=0.3*t",l=0.6,3,
"""
    for name in ("robots",):
        (tmp_path / name).symlink_to(ROOT / name)
    f = tmp_path / "jobs.csv"
    f.write_text(text)
    return f


def results(out):
    with open(out / "results.csv", newline="") as f:
        return {r["id"]: r for r in csv.DictReader(f)}


def test_batch_cli_with_a_broken_job_and_resume(tmp_path):
    f = jobs_file(tmp_path)
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "stratplan.cli.main", "batch", f, "--jobs", "2", "--out", out, "--no-plots"]
    p = subprocess.run(cmd, capture_output=True, text=True)
    assert p.returncode == 1, p.stderr
    rows = results(out)
    assert list(rows) == ["hex", "uni", "heis_l", "broken", "wave"]
    assert rows["broken"]["status"] == "failed" and "broken.yaml:" in rows["broken"]["message"]
    assert "YAML syntax error" in rows["broken"]["message"] and "Traceback" not in p.stdout + p.stderr
    params = {"wave": {"l": 0.6}}
    robots = {"hex": "hexapod", "uni": "unicycle", "heis_l": "heisenberg", "wave": "hexapod"}
    asked = {"hex": {"task": "straight"}, "uni": {"goal": {"x": 0.2, "y": 0.4}},
             "heis_l": {"start": {"x1": 0.1}, "goal": {"x3": 0.5}},
             "wave": {"path": {"x": "0.5*sin(pi*t)", "y": "0.3*t"}}}
    for job, robot in robots.items():
        assert rows[job]["status"] == "ok" and int(rows[job]["moves"]) > 0
        _, err, _ = replayed_error(out / job, ROOT / "robots" / f"{robot}.yaml", params.get(job), **asked[job])
        assert err < 1e-6
    stamp = (out / "hex" / "controls.csv").stat().st_mtime_ns
    p = subprocess.run(cmd, capture_output=True, text=True)
    assert p.returncode == 1 and "skipped 4 up-to-date job(s)" in p.stdout
    assert (out / "hex" / "controls.csv").stat().st_mtime_ns == stamp
    assert results(out)["hex"] == rows["hex"]
    # a changed job is planned again
    f.write_text(f.read_text().replace("x=0.2,y=0.4", "x=0.3,y=0.4"))
    p = subprocess.run(cmd, capture_output=True, text=True)
    assert "skipped 3 up-to-date job(s)" in p.stdout


def test_yaml_sweep(tmp_path):
    (tmp_path / "robots").symlink_to(ROOT / "robots")
    f = tmp_path / "sweep.yaml"
    f.write_text("""robot: robots/hexapod.yaml
goal: "x=0.5,y=0.5"
jobs:
  - id: lever
    sweep: {param.l: [0.3, 0.7]}
  - id: goals
    sweep: {goal: ["x=0.2", "y=0.2"], segments: [1, 2]}
""")
    jobs = read_jobs(f)
    assert [j.id for j in jobs] == ["lever-1", "lever-2", "goals-1", "goals-2", "goals-3", "goals-4"]
    assert jobs[1].param == "l=0.7" and jobs[4].goal == "y=0.2" and jobs[3].segments == "2"
    report = run_batch(jobs[:3], tmp_path / "out", plots=True)
    assert [r["status"] for r in report["rows"]] == ["ok"] * 3
    assert (tmp_path / "out" / "summary.png").exists()
    _, err, _ = replayed_error(tmp_path / "out" / "lever-2", ROOT / "robots/hexapod.yaml", {"l": 0.7},
                               task="straight", goal={"x": 0.5, "y": 0.5})
    assert err < 1e-6


def test_batch_on_a_local_dask_cluster(tmp_path):
    pytest.importorskip("dask.distributed")
    f = jobs_file(tmp_path)
    jobs = [j for j in read_jobs(f) if j.id in ("uni", "heis_l", "broken")]
    executor = DaskExecutor(None, workers=2, processes=False)
    try:
        report = run_batch(jobs, tmp_path / "dask", executor, plots=False)
    finally:
        executor.close()
    status = {r["id"]: r["status"] for r in report["rows"]}
    assert status == {"uni": "ok", "heis_l": "ok", "broken": "failed"}
    _, err, _ = replayed_error(tmp_path / "dask" / "uni", ROOT / "robots/unicycle.yaml", goal={"x": 0.2, "y": 0.4})
    assert err < 1e-6


@pytest.mark.parametrize("address, needle", [
    ("", "needs the scheduler's address"), ("   ", "needs the scheduler's address"),
    ("http://[::1", "is not a scheduler address"),  # was an internal error (ValueError: unknown scheme)
    ("tcp://localhost:notaport", "is not a scheduler address"), ("tcp://", "is not a scheduler address"),
    ("inproc://x", "is not a scheduler address"), ("tls://localhost:8786", "is not a scheduler address"),  # by dask
])
def test_malformed_dask_scheduler_addresses_are_refused(address, needle):
    pytest.importorskip("dask.distributed")
    import gc

    from dask.distributed import Client

    def clients():
        return {id(c): c for c in gc.get_objects() if isinstance(c, Client)}  # the objects, kept alive

    before = clients()
    with pytest.raises(UsageError, match=needle):
        DaskExecutor(address)
    # no Client left behind: a half-built one, left to the garbage collector, was collected in the next
    # local batch's forked workers, where it waited 20 s to close on an event loop that
    # has no thread there (the suite's next two batches took 40 s and 20 s instead of 1 s)
    assert clients().keys() == before.keys()


def test_folders_where_the_batch_writes_files(tmp_path):
    """A folder named results.csv in the batch's folder was an internal error after every job had
    run; a job whose folder could not take its outputs was reported "ok"."""
    f = jobs_file(tmp_path)
    jobs = [j for j in read_jobs(f) if j.id in ("uni", "heis_l")]
    out = tmp_path / "b"
    (out / "results.csv").mkdir(parents=True)
    with pytest.raises(UsageError, match="has a folder named results.csv"):
        run_batch(jobs, out, plots=False)
    assert sorted(p.name for p in out.iterdir()) == ["results.csv"]  # no job ran
    (out / "results.csv").rmdir()
    (out / "uni" / "summary.json").mkdir(parents=True)
    (out / "uni" / "summary.json" / "notes").write_text("mine")
    rows = {r["id"]: r for r in run_batch(jobs, out, plots=False)["rows"]}
    assert rows["uni"]["status"] == "failed" and "did not write" in rows["uni"]["message"]
    assert rows["heis_l"]["status"] == "ok" and (out / "uni" / "summary.json" / "notes").read_text() == "mine"


def test_bad_jobs_files(tmp_path):
    from stratplan import SpecError

    bad = tmp_path / "bad.csv"
    bad.write_text("id,robot,colour\na,robots/x.yaml,red\n")
    with pytest.raises(SpecError, match="unknown column 'colour'"):
        read_jobs(bad)
    bad.write_text("id,robot\n../escape,robots/x.yaml\n")
    with pytest.raises(SpecError, match="names a folder"):
        read_jobs(bad)
    # an unquoted multi-coordinate goal: the job planned to x=1 and dropped y=0.5 without a word
    (tmp_path / "robots").mkdir()
    (tmp_path / "robots" / "x.yaml").write_text("name: x\n")
    bad.write_text("id,robot,goal\nok,robots/x.yaml,\"x=1,y=0.5\"\na,robots/x.yaml,x=1,y=0.5\n")
    with pytest.raises(SpecError, match="this row has 4 cells for the 3 columns") as exc:
        read_jobs(bad)
    assert exc.value.line == 3 and 'quote a value that holds commas' in str(exc.value)
    bad.write_text("id,robot,goal,goal\na,robots/x.yaml,x=1,x=2\n")  # the last one was kept silently
    with pytest.raises(SpecError, match="column 'goal' appears twice"):
        read_jobs(bad)
    bad.write_text("id,robot,goal\nA,robots/x.yaml,x=1\na,robots/x.yaml,x=2\n")  # one folder on macOS
    with pytest.raises(SpecError, match="job ids 'A' and 'a' differ only in case"):
        read_jobs(bad)
    bad.write_text("id,robot,goal\na,robots/x.yaml,x=1\na,robots/x.yaml,x=2\n")
    with pytest.raises(SpecError, match="job id 'a' is used twice"):
        read_jobs(bad)
    bad.write_text("id;robot;goal\na;robots/x.yaml;x=1\n")  # a European spreadsheet's CSV
    with pytest.raises(SpecError, match=r"separated by commas \(this one uses ';'\)"):
        read_jobs(bad)


def test_jobs_set_tol_switching_and_profile(tmp_path):
    """The planner's options as columns: each reaches the plan (summary.json) and the plan replays
    to the job's own tol; a bad value fails only its own job."""
    (tmp_path / "robots").symlink_to(ROOT / "robots")
    f = tmp_path / "jobs.csv"
    f.write_text('id,robot,task,goal,tol,switching,profile\n'
                 'tight,robots/unicycle.yaml,,"x=0.2,y=0.4",1e-11,,smooth\n'
                 'rapid,robots/hexapod.yaml,straight,,,rapid:2,\n'
                 'badtol,robots/unicycle.yaml,,y=0.3,abc,,\n'
                 'badprofile,robots/unicycle.yaml,,y=0.3,,,wavy\n')
    report = run_batch(read_jobs(f), tmp_path / "out", plots=False)
    rows = {r["id"]: r for r in report["rows"]}
    assert [rows[k]["status"] for k in ("tight", "rapid", "badtol", "badprofile")] == ["ok", "ok", "failed", "failed"]
    assert "tol must be a number" in rows["badtol"]["message"]
    assert rows["badprofile"]["message"].startswith("profile 'wavy' is out of range")  # the column, not --profile
    import json
    tight = json.loads((tmp_path / "out" / "tight" / "summary.json").read_text())
    assert tight["tol"] == 1e-11 and tight["profile"] == "smooth"
    rapid = json.loads((tmp_path / "out" / "rapid" / "summary.json").read_text())
    assert rapid["switching"] == "rapid:2"
    _, err, _ = replayed_error(tmp_path / "out" / "tight", ROOT / "robots/unicycle.yaml", goal={"x": 0.2, "y": 0.4})
    assert err < 1e-11
    _, err, _ = replayed_error(tmp_path / "out" / "rapid", ROOT / "robots/hexapod.yaml", task="straight")
    assert err < 1e-6


def test_new_columns_left_empty_keep_old_fingerprints(tmp_path):
    """Columns added to the format do not make every earlier result out of date when left empty."""
    from stratplan.batch import Job, fingerprint

    robot = tmp_path / "r.yaml"
    robot.write_text("x")
    plain = Job("a", str(robot), goal="x=1")
    import hashlib
    import json

    from stratplan import __version__
    old_columns = ["id", "robot", "task", "start", "goal", "path", "param", "segments", "order"]
    old = hashlib.sha256(robot.read_bytes() + json.dumps({k: getattr(plain, k) for k in old_columns},
                                                         sort_keys=True).encode() + __version__.encode())
    assert fingerprint(plain) == old.hexdigest()
    assert fingerprint(plain) != fingerprint(Job("a", str(robot), goal="x=1", tol="1e-9"))
    assert fingerprint(plain) != fingerprint(Job("a", str(robot), goal="x=1", profile="smooth"))
    assert fingerprint(plain) != fingerprint(Job("a", str(robot), goal="x=1", limit="phi=-1:1"))


def test_jobs_set_state_limits_and_sweep_them(tmp_path):
    """(stop 35) A ``limit`` column (as --limit, on top of the robot file's limits), in YAML also as
    [low, high] and swept by ``limit.NAME``: how tight a steering limit the car takes is one batch.
    Each plan replays independently to tol and stays inside its limit at 16 instants of every move;
    a bad limit fails its own job, and a [low, high] that is not a pair is refused at its line."""
    import json

    import numpy as np

    from independent_replay import replay_controls

    (tmp_path / "robots").symlink_to(ROOT / "robots")
    f = tmp_path / "jobs.yaml"
    f.write_text("robot: robots/car.yaml\ngoal: {y: 0.5}\ntol: 1e-9\njobs:\n"
                 "  - id: tight\n    limit: {phi: [-0.05, 0.05]}\n"
                 "  - id: width\n    sweep: {limit.phi: [[-0.3, 0.3], \"-0.02:0.02\", [null, 0.01]]}\n"
                 "  - id: text\n    limit: \"phi=-0.05:0.05,theta=-0.3:0.3\"\n"
                 "  - id: bad\n    limit: {phi: \"0.05\"}\n")
    report = run_batch(read_jobs(f), tmp_path / "out", plots=False)
    rows = {r["id"]: r for r in report["rows"]}
    assert rows["bad"]["status"] == "failed" and "give LOW:HIGH" in rows["bad"]["message"]
    bounds = {"tight": {"phi": (-0.05, 0.05)}, "width-1": {"phi": (-0.3, 0.3)}, "width-2": {"phi": (-0.02, 0.02)},
              "width-3": {"phi": (None, 0.01)}, "text": {"phi": (-0.05, 0.05), "theta": (-0.3, 0.3)}}
    robot = (ROOT / "robots/car.yaml").read_text()
    state = ["x", "y", "theta", "phi"]
    for job, limits in bounds.items():
        assert rows[job]["status"] == "ok", rows[job]
        out = tmp_path / "out" / job
        assert json.loads((out / "summary.json").read_text())["limits"] == {k: list(v) for k, v in limits.items()}
        dense = []
        final, _ = replay_controls((out / "controls.csv").read_text(), robot, [0, 0, 0, 0], samples=16, dense=dense)
        assert np.linalg.norm(final - [0, 0.5, 0, 0]) < 1e-9
        for name, (low, high) in limits.items():
            q = np.array(dense)[:, state.index(name)]
            assert (low is None or q.min() >= low - 1e-9) and q.max() <= high + 1e-9, (job, name)
    with open(tmp_path / "out" / "results.csv", newline="") as fh:
        swept = {r["id"]: r["limit.phi"] for r in csv.DictReader(fh)}
    assert swept["width-1"] == "-0.3:0.3" and swept["width-3"] == ":0.01" and swept["tight"] == ""
    f.write_text("robot: robots/car.yaml\njobs:\n  - id: a\n    limit: {phi: [-1, 0, 1]}\n")
    with pytest.raises(Exception, match="jobs.yaml:4.*a limit is \\[low, high\\]"):
        read_jobs(f)


def test_chosen_plots_and_a_rerun_that_asks_for_more_plots(tmp_path):
    """--plots names each job's pictures; a job first run without plots is run again (not skipped as
    up to date) when plots are asked for, and its plans replay to the goal."""
    (tmp_path / "robots").symlink_to(ROOT / "robots")
    f = tmp_path / "jobs.csv"
    f.write_text('id,robot,task,goal\nhex,robots/hexapod.yaml,straight,\nuni,robots/unicycle.yaml,,"x=0.2,y=0.4"\n')
    out = tmp_path / "out"
    run_batch(read_jobs(f), out, plots=False)
    assert not list(out.glob("*/*.png")) and not (out / "summary.png").exists()
    report = run_batch(read_jobs(f), out, plots="path")
    assert report["skipped"] == []  # it asked for a picture the first run did not make
    assert {p.relative_to(out).as_posix() for p in out.glob("*/*.png")} == {"hex/path.png", "uni/path.png"}
    assert (out / "summary.png").exists()
    assert run_batch(read_jobs(f), out, plots=["path"])["skipped"] == ["hex", "uni"]
    assert run_batch(read_jobs(f), out, plots=False)["skipped"] == ["hex", "uni"]  # fewer plots: up to date
    report = run_batch(read_jobs(f), out, plots=True)
    assert report["skipped"] == []
    assert {p.name for p in (out / "hex").glob("*.png")} == {"path.png", "states.png", "gait.png", "convergence.png"}
    _, err, _ = replayed_error(out / "uni", ROOT / "robots/unicycle.yaml", goal={"x": 0.2, "y": 0.4})
    assert err < 1e-6
    with pytest.raises(UsageError, match="no plot named 'paths'"):
        run_batch(read_jobs(f), out, plots="paths")


def test_a_planted_job_record_neither_blocks_nor_breaks_a_rerun(tmp_path):
    """A FIFO planted as a job's job.json blocked the rerun forever (it was read to see whether the
    job is up to date); a 200,000-deep JSON raised RecursionError. Both now just run the job again."""
    import os

    f = jobs_file(tmp_path)
    out = tmp_path / "b"
    cmd = [sys.executable, "-m", "stratplan.cli.main", "batch", str(f), "--out", str(out), "--no-plots", "--jobs", "1"]
    subprocess.run(cmd, cwd=ROOT, capture_output=True, timeout=300)
    (out / "uni" / "job.json").unlink()
    os.mkfifo(out / "uni" / "job.json")
    (out / "hex" / "job.json").write_text("[" * 200_000)
    p = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert p.returncode == 1 and "internal error" not in p.stdout + p.stderr  # the broken job fails as before
    assert "skipped 2 up-to-date" in p.stdout, p.stdout  # heis_l and wave; uni and hex ran again
    rows = {r["id"]: r for r in csv.DictReader(open(out / "results.csv"))}
    assert rows["uni"]["status"] == rows["hex"]["status"] == "ok"
    assert (out / "uni" / "job.json").is_file()


def test_a_robot_file_swapped_for_a_fifo_does_not_block_a_rerun(tmp_path):
    """The fingerprint of an up-to-date job read the robot file with read_bytes: a FIFO there blocked."""
    import os

    (tmp_path / "u.yaml").write_text((ROOT / "robots" / "unicycle.yaml").read_text())
    (tmp_path / "jobs.csv").write_text("id,robot,task\na,u.yaml,parallel_park\n")
    cmd = [sys.executable, "-m", "stratplan.cli.main", "batch", str(tmp_path / "jobs.csv"), "--out",
           str(tmp_path / "b"), "--no-plots", "--jobs", "1"]
    assert subprocess.run(cmd, cwd=ROOT, capture_output=True, timeout=300).returncode == 0
    (tmp_path / "u.yaml").unlink()
    os.mkfifo(tmp_path / "u.yaml")
    p = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert p.returncode == 1 and "is not a regular file" in p.stdout + p.stderr, p.stdout + p.stderr


def test_yaml_jobs_take_goals_as_mappings_like_the_robot_files_tasks(tmp_path):
    """goal: {x: 1} (the form of a robot file's tasks) failed each job with 'not of the form
    name=value'; a list outside sweep failed at run time. Now the mapping is the CSV text, and a
    list (or a mapping where none belongs) is refused at its line."""
    (tmp_path / "robots").symlink_to(ROOT / "robots")
    f = tmp_path / "jobs.yaml"
    f.write_text("robot: robots/unicycle.yaml\njobs:\n  - id: a\n    goal: {x: 0.2, y: 0.4}\n    param: {}\n"
                 "  - id: b\n    sweep: {goal: [{y: 0.3}, \"x=0.1\"]}\n")
    jobs = {j.id: j for j in read_jobs(f)}
    assert jobs["a"].goal == "x=0.2,y=0.4" and jobs["a"].param == ""
    assert (jobs["b-1"].goal, jobs["b-2"].goal) == ("y=0.3", "x=0.1")
    rows = {r["id"]: r for r in run_batch(list(jobs.values()), tmp_path / "out", plots=False)["rows"]}
    assert all(r["status"] == "ok" for r in rows.values()), rows
    _, err, _ = replayed_error(tmp_path / "out" / "a", ROOT / "robots/unicycle.yaml", goal={"x": 0.2, "y": 0.4})
    assert err < 1e-6
    from stratplan import SpecError

    for bad, needle in [("    tol: [1e-9]\n", "a list of values goes under sweep"),
                        ("    tol: {x: 1}\n", "a mapping is only for start, goal, path, param")]:
        f.write_text("robot: robots/unicycle.yaml\njobs:\n  - id: a\n    goal: {x: 0.2}\n" + bad)
        with pytest.raises(SpecError, match=needle):
            read_jobs(f)


def test_a_robot_file_edited_while_its_job_runs_is_not_recorded_as_up_to_date(tmp_path, monkeypatch):
    """The fingerprint was taken after the plan: a job in flight while its robot file was edited was
    recorded as up to date with the edited file, and a rerun skipped its stale plan. Now the job
    fails saying so, and the rerun plans it from the edited file."""
    from stratplan.planning import planner

    robot = tmp_path / "u.yaml"
    robot.write_text((ROOT / "robots" / "unicycle.yaml").read_text())
    (tmp_path / "jobs.csv").write_text("id,robot,goal\na,u.yaml,y=0.5\n")
    real_plan = planner.plan

    def plan_while_editing(model, *args, **kw):
        result = real_plan(model, *args, **kw)
        robot.write_text(robot.read_text().replace("turn: [0, 0, 1]", "turn: [0, 0, 2]"))
        return result

    monkeypatch.setattr(planner, "plan", plan_while_editing)
    run_batch(read_jobs(tmp_path / "jobs.csv"), tmp_path / "b", plots=False)
    row = results(tmp_path / "b")["a"]
    assert row["status"] == "failed" and "changed while the job ran" in row["message"], row
    monkeypatch.setattr(planner, "plan", real_plan)
    report = run_batch(read_jobs(tmp_path / "jobs.csv"), tmp_path / "b", plots=False)
    assert report["skipped"] == [] and results(tmp_path / "b")["a"]["status"] == "ok"
    _, error, _ = replayed_error(tmp_path / "b" / "a", robot, goal={"y": 0.5})
    assert error < 1e-6


def _children(pid):
    """Pids of the processes whose parent is ``pid`` (Linux's /proc)."""
    out = []
    for entry in Path("/proc").iterdir():
        try:
            if entry.name.isdigit() and (entry / "stat").read_text().rsplit(")", 1)[1].split()[1] == str(pid):
                out.append(int(entry.name))
        except (OSError, IndexError):
            pass
    return out


def _alive(pid):
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def _started_batch(tmp_path, jobs=40):
    """A batch of small hexapod jobs on 2 workers, returned once both workers run."""
    import signal
    import time

    (tmp_path / "robots").symlink_to(ROOT / "robots")
    rows = "".join(f'j{i},robots/hexapod.yaml,"x={0.1 + 0.01 * i:.2f},y=0.1"\n' for i in range(jobs))
    (tmp_path / "jobs.csv").write_text("id,robot,goal\n" + rows)
    cmd = [sys.executable, "-m", "stratplan.cli.main", "batch", tmp_path / "jobs.csv", "--jobs", "2",
           "--out", tmp_path / "out", "--no-plots"]
    # Ctrl-C's default action in the batch even where this run ignores SIGINT (a job started in the
    # background of a shell: Python then installs no handler of its own, and SIGINT would do nothing)
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.monotonic() + 60
    while len(_children(p.pid)) < 2 and time.monotonic() < deadline:
        time.sleep(0.05)
    workers = _children(p.pid)
    assert len(workers) >= 2, "the batch did not start its workers"
    return p, workers


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
@pytest.mark.parametrize("name, code, said", [("SIGINT", 130, "interrupted"), ("SIGTERM", 143, "terminated")])
def test_an_interrupted_batch_stops_its_workers_at_once(tmp_path, name, code, said):
    """Ctrl-C (or a scheduler's SIGTERM) waited for every queued job before it exited, and a SIGTERM
    left the workers running the queue; now both stop the workers, record the finished jobs and exit."""
    import signal
    import time

    p, workers = _started_batch(tmp_path)
    time.sleep(0.5)
    p.send_signal(getattr(signal, name))
    t = time.monotonic()
    _, err = p.communicate(timeout=60)
    assert time.monotonic() - t < 10 and p.returncode == code and err.strip().endswith(f"stratplan: {said}")
    assert "Traceback" not in err
    time.sleep(0.5)
    assert not any(_alive(w) for w in workers)
    done = {d.name for d in (tmp_path / "out").iterdir() if (d / "job.json").exists()}
    assert len(done) < 40 and set(results(tmp_path / "out")) <= done  # results.csv: finished jobs only
    p = subprocess.run([sys.executable, "-m", "stratplan.cli.main", "batch", tmp_path / "jobs.csv", "--jobs", "2",
                        "--out", tmp_path / "out", "--no-plots"], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0 and len(results(tmp_path / "out")) == 40  # a rerun finishes the rest


@pytest.mark.parametrize("stop", ["close", "interrupt"])
def test_a_stopped_local_executor_leaves_no_thread_running(stop):
    """(stop 25) CI failed once: after Ctrl-C the batch printed "stratplan: interrupted" and then
    "Exception ignored in: <module 'threading'> ... OSError: [Errno 9] Bad file descriptor". The
    pool's own thread was still running when the interpreter exited (shutdown(wait=False) forgets
    it), and Python 3.11 wakes it at exit through a pipe it may be closing. Now the stopped
    executor waits for that thread, so nothing of the pool is left to race the exit."""
    import threading
    import time

    from stratplan.batch import LocalExecutor

    before = {t for t in threading.enumerate() if not t.daemon}
    finished = LocalExecutor(2).run(time.sleep, [(0.2,)] * 20)
    next(finished)
    if stop == "close":  # the caller stopped (run_batch's finally)
        finished.close()
    else:  # Ctrl-C while the executor waits for a job
        with pytest.raises(KeyboardInterrupt):
            finished.throw(KeyboardInterrupt)
    left = [t.name for t in threading.enumerate() if not t.daemon and t not in before]
    assert not left


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_workers_of_a_killed_batch_do_not_wait_forever(tmp_path):
    """kill -9 of the batch left its workers waiting for jobs forever."""
    import time

    p, workers = _started_batch(tmp_path)
    p.kill()
    p.communicate(timeout=60)
    deadline = time.monotonic() + 10
    while any(_alive(w) for w in workers) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not any(_alive(w) for w in workers)


def test_a_sweep_of_one_coordinate_or_parameter_and_its_columns_in_results(tmp_path):
    """(stop 24) 'sweep: {goal.y: [...]}' was refused ("cannot sweep 'goal.y'"), so a grid of goals
    had to be written out whole; and results.csv did not say which values a swept job had. Now
    start.NAME, goal.NAME, path.NAME and param.NAME set one name on top of the job's own (or its
    swept) column, and results.csv has a column per swept key after its own."""
    (tmp_path / "robots").symlink_to(ROOT / "robots")
    f = tmp_path / "grid.yaml"
    f.write_text("""robot: robots/unicycle.yaml
jobs:
  - id: grid
    goal: {x: 0.2, y: 9}
    sweep: {goal.y: [0.1, 0.3], start.theta: [0, 0.1]}
  - id: mixed
    sweep: {param.l: [1], goal: [{x: 0.1}, "x=0.2,y=0.2"], goal.y: [0.4]}
""")
    jobs = {j.id: j for j in read_jobs(f)}
    assert [(jobs[f"grid-{n}"].goal, jobs[f"grid-{n}"].start) for n in (1, 2, 3, 4)] == [
        ("x=0.2,y=0.1", "theta=0"), ("x=0.2,y=0.1", "theta=0.1"), ("x=0.2,y=0.3", "theta=0"), ("x=0.2,y=0.3", "theta=0.1")]
    assert (jobs["mixed-1"].goal, jobs["mixed-2"].goal) == ("x=0.1,y=0.4", "x=0.2,y=0.4")  # on top of the swept goal
    assert jobs["mixed-1"].param == "l=1" and jobs["mixed-1"].swept == {"param.l": 1, "goal": {"x": 0.1}, "goal.y": 0.4}
    grid = [jobs[f"grid-{n}"] for n in (1, 2, 3, 4)]
    report = run_batch(grid, tmp_path / "out", plots=False)
    assert [r["status"] for r in report["rows"]] == ["ok"] * 4, report["rows"]
    with open(tmp_path / "out" / "results.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert list(rows[0])[-2:] == ["goal.y", "start.theta"]
    assert [(r["goal.y"], r["start.theta"]) for r in rows] == [("0.1", "0"), ("0.1", "0.1"), ("0.3", "0"), ("0.3", "0.1")]
    _, err, _ = replayed_error(tmp_path / "out" / "grid-4", ROOT / "robots/unicycle.yaml",
                               start={"theta": 0.1}, goal={"x": 0.2, "y": 0.3})
    assert err < 1e-6
    from stratplan import SpecError

    for bad in ("goal.: [1]", "goal.y.z: [1]", "tol.x: [1]", "goal.1y: [1]"):
        f.write_text(f"robot: robots/unicycle.yaml\njobs:\n  - id: a\n    sweep: {{{bad}}}\n")
        with pytest.raises(SpecError, match="cannot sweep"):
            read_jobs(f)


def test_a_swept_parameter_replaces_the_jobs_own_value(tmp_path):
    """(stop 24) param: "l=0.5" with sweep {param.l: [...]} made "l=0.5,l=0.3", which every job
    failed with "'l' is given twice"; the swept value now takes the parameter's place. A sweep of
    a parameter the job does not give appends it, byte for byte as before (old fingerprints hold)."""
    (tmp_path / "robots").symlink_to(ROOT / "robots")
    f = tmp_path / "p.yaml"
    f.write_text("robot: robots/hexapod.yaml\ntask: straight\nparam: \"l=0.5, w=atan2(1, 2)\"\njobs:\n"
                 "  - id: a\n    sweep: {param.l: [0.3]}\n  - id: b\n    param: \"\"\n    sweep: {param.l: [0.3]}\n")
    jobs = {j.id: j for j in read_jobs(f)}
    assert jobs["a-1"].param == "l=0.3,w=atan2(1, 2)"
    assert jobs["b-1"].param == "l=0.3"


def test_a_job_on_a_file_of_one_task_plans_that_task(tmp_path):
    """(stop 42) As ``stratplan plan`` does: a job naming no task, goal or path plans the robot file's
    only task; on a file of several it fails, naming them, and the other jobs go on."""
    (tmp_path / "robots").symlink_to(ROOT / "robots")
    (tmp_path / "one.yaml").write_text("name: one\nstate: [x, y, z]\nstrata:\n  - name: s\n    fields:\n"
                                       "      a: [1, 0, -y]\n      b: [0, 1, x]\ntasks:\n  lift: {goal: {z: 0.5}}\n")
    f = tmp_path / "jobs.csv"
    f.write_text("id,robot,task,goal\nonly,one.yaml,,\nmany,robots/unicycle.yaml,,\n")
    rows = {r["id"]: r for r in run_batch(read_jobs(f), tmp_path / "out", plots=False)["rows"]}
    assert rows["only"]["status"] == "ok" and rows["many"]["status"] == "failed"
    assert "give task (its tasks: parallel_park, diagonal, sideways_far), goal or path" in rows["many"]["message"]
    _, err, _ = replayed_error(tmp_path / "out" / "only", tmp_path / "one.yaml", task="lift")
    assert err < 1e-12
