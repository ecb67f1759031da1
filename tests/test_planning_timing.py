"""Controls a robot can execute (planning.timing): smooth profiles, real durations from input limits,
the sampled input signal and the effort, each checked on the independent replay of controls.csv."""
import csv
import io
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from conftest import replayed_error, requested
from independent_replay import replay_controls
from stratplan import load_robot, plan, write_outputs

ROOT = Path(__file__).resolve().parents[1]
ROBOTS = ROOT / "robots"
CASES = [("unicycle.yaml", "parallel_park"), ("hexapod.yaml", "straight"), ("car_trailer.yaml", "sideways"),
         ("quadruped.yaml", "turn"), ("fingers.yaml", "reorient")]


def rows(out):
    return list(csv.DictReader(io.StringIO((out / "controls.csv").read_text())))


def signal(row, s):
    """u(s) of a controls.csv row, rebuilt from the README's formula."""
    a = {k: float(v) for k, v in row.items() if k not in ("segment", "move", "stratum", "t_start", "duration",
                                                             "profile")}
    shape = 1 - np.cos(2 * np.pi * s / float(row["duration"])) if row["profile"] == "smooth" else np.ones_like(s)
    return {k: v * shape for k, v in a.items()}


@pytest.mark.parametrize("robot, task", CASES)
def test_a_smooth_profile_ends_where_the_constant_one_does(tmp_path, robot, task):
    path = ROBOTS / robot
    r = load_robot(path)
    finals, resolution = {}, 0.0
    for profile in ("constant", "smooth"):
        result = plan(r, task, profile=profile)
        write_outputs(result, tmp_path / profile, plots=False)
        finals[profile], err, _ = replayed_error(tmp_path / profile, path, task=task)
        assert err <= result.problem.tol * 1.01 + 1e-9
        assert all(row["profile"] == profile for row in rows(tmp_path / profile))
        # what two replays of one plan tell apart: the independent one's end against stratplan's
        resolution = max(resolution, float(np.abs(finals[profile] - result.final).max()))
    # 1e-12, or that resolution where it is larger (the trailer's 44 moves of up to 2.9 since stop 37:
    # 2.0e-12 apart, its two replays of one plan 1.1e-12)
    np.testing.assert_allclose(finals["smooth"], finals["constant"], atol=max(1e-12, 2 * resolution))


def test_smooth_inputs_start_and_end_at_zero(tmp_path):
    result = plan(load_robot(ROBOTS / "unicycle.yaml"), "parallel_park", profile="smooth")
    write_outputs(result, tmp_path, plots=False, rate=50)
    for row in rows(tmp_path):
        T = float(row["duration"])
        ends = signal(row, np.array([0.0, T]))
        assert all(abs(v).max() < 1e-15 for v in ends.values())
    t, *U = zip(*[map(float, line.split(",")) for line in (tmp_path / "inputs.csv").read_text().splitlines()[1:]])
    assert t[0] == 0 and np.allclose(np.diff(t), 0.02) and max(t) <= result.duration + 1e-9
    assert np.all(np.abs(np.diff(np.array(U), axis=1)) < 0.3)  # no jumps at 50 Hz


def test_input_limits_stretch_the_moves_in_time(tmp_path):
    path = ROBOTS / "car_trailer.yaml"
    limits = {"drive": 0.5, "steer": 0.8}
    result = plan(load_robot(path), "sideways", profile="smooth", input_limits=limits)
    write_outputs(result, tmp_path, plots=False, rate=20)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["input_limits"] == limits and summary["profile"] == "smooth"
    peak, total, effort = {k: 0.0 for k in limits}, 0.0, 0.0
    for row in rows(tmp_path):
        T = float(row["duration"])
        s = np.linspace(0, T, 201)
        for k, u in signal(row, s).items():
            peak[k] = max(peak[k], float(np.abs(u).max()))
            effort += float(np.trapezoid(u ** 2, s))
        assert T >= 1.0 - 1e-12
        total += T
    assert all(peak[k] <= limits[k] * (1 + 1e-12) for k in limits)
    assert max(peak.values()) >= 0.49  # at least one move is at its limit: just stretched enough
    assert summary["duration"] == pytest.approx(total) and summary["effort"] == pytest.approx(effort, rel=1e-4)
    _, err, _ = replayed_error(tmp_path, path, task="sideways")
    assert err <= result.problem.tol
    # inputs.csv: the same signal, sampled
    lines = (tmp_path / "inputs.csv").read_text().splitlines()
    assert lines[0] == "t,drive,steer" and len(lines) - 1 == math.floor(total * 20 + 1e-9) + 1


def test_effort_is_reported_for_every_plan(tmp_path):
    result = plan(load_robot(ROBOTS / "hexapod.yaml"), "straight")
    write_outputs(result, tmp_path, plots=False)
    summary = json.loads((tmp_path / "summary.json").read_text())
    mine = sum(float(v) ** 2 * float(r["duration"]) for r in rows(tmp_path)
               for k, v in r.items() if k in ("u1", "u2", "u3", "u4"))
    assert summary["effort"] == pytest.approx(mine) and summary["duration"] == len(rows(tmp_path))


def test_the_robot_file_and_the_command_line(tmp_path):
    text = (ROBOTS / "unicycle.yaml").read_text().replace("strata:", "input_limits: {drive: 0.25}\nmove_duration: 2\nstrata:", 1)
    text = text.replace("tasks:", "tasks:\n  soft: {goal: {y: 0.3}, profile: smooth}", 1)
    path = tmp_path / "unicycle.yaml"
    path.write_text(text)
    out = tmp_path / "o"
    p = subprocess.run([sys.executable, "-m", "stratplan.cli.main", "plan", path, "--task", "soft", "--out", out,
                        "--no-plots", "--max-input", "turn=0.4", "--rate", "4"], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["profile"] == "smooth" and summary["move_duration"] == 2.0
    assert summary["input_limits"] == {"drive": 0.25, "turn": 0.4} and " s, smooth)" in p.stdout
    assert all(float(r["duration"]) >= 2.0 for r in rows(out))
    final, _ = replay_controls((out / "controls.csv").read_text(), text, requested(path, task="soft")[0])
    assert np.linalg.norm(final - [0, 0.3, 0]) < 1e-6
    for bad, needle in [("input_limits: {drive: 0.25}", "input_limits: {dive: 0.25}"),
                        ("input_limits: {drive: 0.25}", "input_limits: {drive: -1}"),
                        ("move_duration: 2", "move_duration: 0"),
                        ("move_duration: 2", "move_duration: 1e-9")]:  # below the shortest: refused, the file named
        path.write_text(text.replace(*(bad, needle)))
        p = subprocess.run([sys.executable, "-m", "stratplan.cli.main", "plan", path, "--task", "soft", "--out", out],
                           capture_output=True, text=True)
        assert p.returncode == 2 and "unicycle.yaml:" in p.stderr and len(p.stderr.splitlines()) == 1, p.stderr
    path.write_text(text)
    for args in (["--max-input", "zz=1"], ["--max-input", "turn=0"], ["--rate", "0"], ["--profile", "jerky"]):
        p = subprocess.run([sys.executable, "-m", "stratplan.cli.main", "plan", path, "--task", "soft", "--out", out,
                            *args], capture_output=True, text=True)
        assert p.returncode == 2 and len(p.stderr.splitlines()) == 1, (args, p.stderr)
