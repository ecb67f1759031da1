import atexit
import json
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import Phase, settings

# CI: a fixed seed and no shrinking, so a run's length is bounded and failures are reproducible
settings.register_profile("ci", derandomize=True, phases=[Phase.explicit, Phase.reuse, Phase.generate])
if os.environ.get("CI"):
    settings.load_profile("ci")

# the disk cache of symbolic work goes to a folder of this test session, never the user's, and is
# removed when the session ends (each run used to leave one in the temporary folder)
if "STRATPLAN_CACHE" not in os.environ:
    os.environ["STRATPLAN_CACHE"] = tempfile.mkdtemp(prefix="stratplan-test-cache-")
    atexit.register(shutil.rmtree, os.environ["STRATPLAN_CACHE"], ignore_errors=True)

from independent_replay import contact_function, replay_controls, requested_problem, stratum_contacts

ROOT = Path(__file__).resolve().parents[1]
ROBOTS = ROOT / "robots"


@pytest.fixture
def robots_dir():
    return ROBOTS


REQUEST_KEYS = ("task", "start", "goal", "path")


def request_of(kw) -> dict:
    """The part of plan()'s keyword arguments that says what was asked for."""
    return {k: kw[k] for k in REQUEST_KEYS if kw.get(k) is not None}


def requested(robot_path, params=None, **request):
    """(start, goal) the test asked for (``task``, ``start``, ``goal``, ``path``), from its own values and
    the robot file, evaluated by independent_replay.py: never taken from the planner's outputs."""
    _, x0, x1 = requested_problem(Path(robot_path).read_text(), params, **request)
    return x0, x1


_LAST_REPLAY = {}


def replayed(controls_text: str, robot_text: str, x0, params=None):
    """replay_controls, remembered for the last plan: a test that checks the error and then the move
    starts of the same written plan replays it once (the trailer's turn_round: 9 s a replay)."""
    key = (controls_text, robot_text, tuple(np.asarray(x0, dtype=float)), tuple(sorted((params or {}).items())))
    if key not in _LAST_REPLAY:
        _LAST_REPLAY.clear()
        _LAST_REPLAY[key] = replay_controls(controls_text, robot_text, x0, params)
    final, starts = _LAST_REPLAY[key]
    return final.copy(), [(stratum, x.copy()) for stratum, x in starts]  # a caller may change its copy


def replayed_error(out_dir: Path, robot_path: Path, params=None, **request):
    """Replay controls.csv of a written plan independently from the start the test asked for; return
    (final, error to the goal the test asked for, summary). ``request``: task, start, goal, path."""
    x0, goal = requested(robot_path, params, **request)
    summary = json.loads((out_dir / "summary.json").read_text())
    np.testing.assert_allclose([summary["start"][k] for k in summary["start"]], x0, atol=1e-12)
    final, _ = replayed((out_dir / "controls.csv").read_text(), Path(robot_path).read_text(), x0, params)
    return final, float(np.linalg.norm(final - goal)), summary


def assert_replays(result, robot_path, atol: float = 1e-9, **request) -> float:
    """Write the plan's controls.csv and replay it with independent_replay.py (no planner code) from
    the start the test asked for: it must end where the planner says, with the error it reports
    against the goal the test asked for. Returns that replayed error."""
    from stratplan import write_outputs

    params = {k: float(v) for k, v in result.robot.parameters.items()}
    with tempfile.TemporaryDirectory() as folder:
        write_outputs(result, folder, plots=False)
        final, err, _ = replayed_error(Path(folder), robot_path, params, **request)
    np.testing.assert_allclose(final, result.final, atol=atol)
    assert abs(err - result.error) <= atol
    return err


def assert_moves_start_touching(out_dir: Path, robot_path: Path, params=None, **request):
    """Every move of controls.csv begins with its stratum's contacts touching (within 1e-9)."""
    x0, _ = requested(robot_path, params, **request)
    text = Path(robot_path).read_text()
    _, starts = replayed((out_dir / "controls.csv").read_text(), text, x0, params)
    owned = stratum_contacts(text)
    contacts = contact_function(text, params)
    for k, (stratum, x) in enumerate(starts, start=1):
        if not owned[stratum]:
            continue
        values = contacts(x)
        for c in owned[stratum]:
            assert abs(values[c]) <= 1e-9, f"move {k} on {stratum} starts with {c} = {values[c]}"
    return len(starts)


def replay_passes(out_dir: Path, robot_path: Path, params=None, **request):
    """The state after each kept pass, replayed independently from the start the test asked for
    (the pass boundaries are the move counts of summary.json; plans without lowering or lifting)."""
    summary = json.loads((out_dir / "summary.json").read_text())
    rows = (out_dir / "controls.csv").read_text().splitlines()
    counts = [p["moves"] for p in summary["passes"]]
    assert sum(counts) == len(rows) - 1, "a plan with lowering or lifting moves"
    x, _ = requested(robot_path, params, **request)
    out, used = [], 0
    text = Path(robot_path).read_text()
    for count in counts:
        chunk = "\n".join([rows[0]] + rows[1 + used:1 + used + count]) + "\n"
        x, _ = replay_controls(chunk, text, x, params)
        out.append(x)
        used += count
    return out


def walker_text(legs, side, stance: str, min_down: int, extra: str = "") -> str:
    """A leg template robot (body x, y, theta; per leg phi and h): ``stance`` is the swing's stance
    mapping as YAML text, the air swing moves phi alone and lift raises h; ``extra``: more top-level
    YAML (order, limits)."""
    return f"""name: rwalker
parameters: {{l: 0.4}}
state: [x, y, theta]
legs:
  names: [{', '.join(legs)}]
  parameters: {{side: [{', '.join(map(str, side))}]}}
  coordinates: [phi, h]
  contact: h
  inputs:
    swing:
      stance: {stance}
      air: {{phi: 1}}
    lift:
      air: {{h: 1}}
  allowed: {{min_down: {min_down}}}
{extra}"""
