"""The replay on the true stratified equations (stratplan.replay)."""
import numpy as np

from stratplan.model import build_robot
from stratplan.replay import replay_moves
from stratplan.spec import parse_spec


class Move:
    def __init__(self, stratum, input, amplitude, duration=1.0):
        self.stratum, self.input, self.amplitude, self.duration = stratum, input, amplitude, duration


def test_replay_of_a_rotation_and_the_integrator_fallback():
    text = ("name: rotor\nstate: [x, y, z]\nstrata:\n  - name: s\n    fields:\n"
            "      spin: [-y, x, 0]\n      lift: [0, 0, 1]\n")
    robot = build_robot(parse_spec(text, "rotor.yaml"))
    assert robot.stratum("s").flows[0].structure.blocks == ((0, 1),)
    np.testing.assert_allclose(replay_moves(robot, [1.0, 0.0, 0.0], [Move("s", "spin", np.pi / 2)]).final,
                               [0, 1, 0], atol=1e-12)
    robot.stratum("s").flows[0] = None  # no structure: DOP853 integrates it
    np.testing.assert_allclose(replay_moves(robot, [1.0, 0.0, 0.0], [Move("s", "spin", np.pi / 2)]).final,
                               [0, 1, 0], atol=1e-11)
