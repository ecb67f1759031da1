"""Every robot in robots/ reaches each of its tasks with the defaults (issue 4, section 5).

Each plan is replayed independently of the planner, and every move must begin with its stratum's
contacts touching."""
from pathlib import Path

import numpy as np
import pytest
import yaml
from stratplan import load_robot, plan, write_outputs

from conftest import assert_moves_start_touching, replayed_error

ROBOTS = Path(__file__).resolve().parents[1] / "robots"
CASES = [(p.name, task) for p in sorted(ROBOTS.glob("*.yaml"))
         for task in (yaml.safe_load(p.read_text()).get("tasks") or {})]


def test_library_has_the_robots_the_issue_names():
    names = {p.stem for p in ROBOTS.glob("*.yaml")}
    assert {"hexapod", "hexapod_wave", "biped", "quadruped", "octopod", "fingers", "unicycle",
            "heisenberg", "chained4", "chained5", "free_step3", "car", "coupled_walker"} <= names
    for p in ROBOTS.glob("*.yaml"):
        doc = yaml.safe_load(p.read_text())
        assert len(doc.get("description", "")) > 80 and doc.get("tasks"), p.name
    assert len(load_robot(ROBOTS / "octopod.yaml").spec.template.legs) >= 8
    assert [s.name for s in load_robot(ROBOTS / "biped.yaml").strata] == ["S12", "S1", "S2"]


@pytest.mark.parametrize("robot, task", CASES)
def test_every_task_reaches_tol(tmp_path, robot, task):
    path = ROBOTS / robot
    result = plan(load_robot(path), task)
    assert result.converged, (robot, task, result.error)
    write_outputs(result, tmp_path, plots=False)
    final, err, _ = replayed_error(tmp_path, path, task=task)
    np.testing.assert_allclose(final, result.final, atol=1e-9)
    assert err <= result.problem.tol * 1.01 + 1e-9
    assert assert_moves_start_touching(tmp_path, path, task=task) == len(result.moves)
