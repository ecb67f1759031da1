"""The benchmark's own pieces: its robots, its common replay, its verdict, and (when casadi is
installed) the CasADi peer on a small task. The timings themselves are the benchmark's business."""
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

import common  # noqa: E402
import peers  # noqa: E402
import scaling  # noqa: E402
from stratplan import load_robot, plan  # noqa: E402
from stratplan.planning.paths import ExpressionPath, PathPiece, ShiftedPath, StraightPath  # noqa: E402

from conftest import assert_replays  # noqa: E402


@pytest.mark.parametrize("m", [2, 4])
def test_free_step2_systems_are_steered_exactly_in_one_pass(tmp_path, m):
    (tmp_path / "f.yaml").write_text(scaling.free_step2_text(m))
    robot = load_robot(tmp_path / "f.yaml", cache=False)
    assert robot.n == m + m * (m - 1) // 2
    result = plan(robot, "reach", iterations=1, fixed_segments=True)
    assert assert_replays(result, tmp_path / "f.yaml", task="reach") < 1e-12
    final, _ = common.replay(robot, result.problem.start, common.pieces_from_moves(robot, result.moves))
    assert np.linalg.norm(final - result.problem.goal) < 1e-12


def test_walker_template_and_the_common_replay(tmp_path):
    (tmp_path / "w.yaml").write_text(scaling.walker_text(3))
    robot = load_robot(tmp_path / "w.yaml", cache=False)
    assert robot.n == 9 and robot.stratum_count() == 4
    result = plan(robot, "forward", tol=1e-10)
    assert assert_replays(result, tmp_path / "w.yaml", task="forward") < 1e-9
    pieces = common.pieces_from_moves(robot, result.moves)
    final, contact = common.replay(robot, result.problem.start, pieces)
    np.testing.assert_allclose(final, result.final, atol=1e-10)  # the planner's own replay agrees
    assert contact < 1e-9 and np.linalg.norm(final - result.problem.goal) < 1e-9
    assert common.effort(pieces) == pytest.approx(sum(m.amplitude ** 2 for m in result.moves))
    assert 0.0 < scaling.growth_exponent([1, 2, 4], [3.0, 6.0, 12.0]) == pytest.approx(1.0)


def test_mode_schedule_and_waypoints():
    robot = load_robot(ROOT / "robots" / "hexapod.yaml", cache=False)
    result = plan(robot, "straight")
    assert assert_replays(result, ROOT / "robots" / "hexapod.yaml", task="straight") < 1e-6
    schedule = peers.mode_schedule(result)
    assert sum(d for _, _, d in schedule) == len(result.moves)
    assert all(a[:2] != b[:2] for a, b in zip(schedule, schedule[1:]))  # consecutive phases differ
    pts = common.waypoints(result.problem)
    assert len(pts) == 4 and np.allclose(pts[-1], result.problem.goal)


def test_verdict_counts_round_off_as_a_tie():
    import run

    rows = [{"task": "t", "method": "stratplan", "plan_seconds": 0.01, "final_error": 2e-15},
            {"task": "t", "method": "casadi", "grid": "g", "plan_seconds": 0.2, "final_error": 7e-16},
            {"task": "t", "method": "casadi", "grid": "h", "plan_seconds": 0.03, "final_error": 1e-8},
            {"task": "t", "method": "python-control", "grid": "c", "plan_seconds": 1.0, "final_error": 1e-13}]
    got = {v["grid"]: v["met"] for v in run.verdicts(rows)}
    assert got == {"g": True, "h": False, "c": True}  # h: only 3 times faster


def test_vectorised_paths_match_pointwise():
    import sympy

    t = sympy.Symbol("t")
    base = ExpressionPath([sympy.cos(t), sympy.sin(2 * t), t**2], t)
    ts = np.linspace(0, 1, 7)
    for path in (StraightPath([0, 1, 2], [1, 0, 3]), base, PathPiece(base, 0.2, 0.6, [0.5, 0, 0]),
                 ShiftedPath(base, [0, 0, 0], [1, 1, 1])):
        np.testing.assert_allclose(path.points(ts), [path.point(s) for s in ts], atol=1e-15)
        np.testing.assert_allclose(path.velocities(ts), [path.velocity(s) for s in ts], atol=1e-15)


@pytest.mark.skipif(not peers.available("casadi"), reason="casadi is in the bench extra")
def test_casadi_peer_solves_the_unicycle():
    robot = load_robot(ROOT / "robots" / "unicycle.yaml", cache=False)
    result = plan(robot, "parallel_park")
    assert assert_replays(result, ROOT / "robots" / "unicycle.yaml", task="parallel_park") < 1e-6
    peer = peers.CasadiPeer(robot, result.problem, peers.mode_schedule(result), 8)
    pieces, ok = peer.solve()
    final, _ = common.replay(robot, result.problem.start, pieces)
    assert np.linalg.norm(final - result.problem.goal) < 1e-6
    assert common.effort(pieces) < common.effort(common.pieces_from_moves(robot, result.moves))


def test_the_report_keeps_the_sections_measured_by_other_scripts(tmp_path):
    """run.py rewrites REPORT.md; the sections of command.py, profiles.py, limits.py and
    replay_rate.py survive it unchanged, and each script replaces only its own."""
    import command
    import report

    old = ("# stratplan benchmark report\n\nold body\n\n" + command.SECTION + "\n\n| a | 1 |\n\n"
           "## Smooth profiles on every library task\n\n| b | 2 |\n\n## Goals at a limit\n\n| c | 4 |\n\n"
           "## Replay speed\n\n| d | 5 |\n")
    new = report.keep_sections("# stratplan benchmark report\n\nnew body\n", old)
    assert "new body" in new and "old body" not in new
    assert new.endswith(command.SECTION + "\n\n| a | 1 |\n\n## Smooth profiles on every library task\n\n| b | 2 |\n"
                        "\n## Goals at a limit\n\n| c | 4 |\n\n## Replay speed\n\n| d | 5 |\n")
    path = tmp_path / "REPORT.md"
    path.write_text(new)
    command.update_report(command.SECTION + "\n\n| a | 3 |\n", path)
    text = path.read_text()
    assert "| a | 3 |" in text and "| a | 1 |" not in text and "| b | 2 |" in text and "new body" in text
