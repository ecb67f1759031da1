import json
from pathlib import Path

import numpy as np
import pytest

from independent_replay import replay_controls

ROOT = Path(__file__).resolve().parents[1]
ROBOTS = ROOT / "robots"


@pytest.fixture
def robots_dir():
    return ROBOTS


def replayed_error(out_dir: Path, robot_path: Path, params=None):
    """Replay controls.csv of a written plan independently; return (final, error to goal, summary)."""
    summary = json.loads((out_dir / "summary.json").read_text())
    state = list(summary["start"])
    x0 = [summary["start"][k] for k in state]
    goal = np.array([summary["goal"][k] for k in state])
    final, _ = replay_controls((out_dir / "controls.csv").read_text(), Path(robot_path).read_text(), x0, params)
    return final, float(np.linalg.norm(final - goal)), summary
