"""The replay on the true stratified equations (stratplan.replay)."""
import numpy as np
from stratplan.replay import replay_moves


def test_replay_of_a_field_that_is_no_cascade_uses_the_integrator():
    from stratplan.model import build_robot
    from stratplan.spec import parse_spec

    text = ("name: rotor\nstate: [x, y, z]\nstrata:\n  - name: s\n    fields:\n"
            "      spin: [-y, x, 0]\n      lift: [0, 0, 1]\n")
    robot = build_robot(parse_spec(text, "rotor.yaml"))
    assert robot.stratum("s").cascade == [None, 0]

    class M:
        stratum, input, amplitude, duration = "s", "spin", np.pi / 2, 1.0

    np.testing.assert_allclose(replay_moves(robot, [1.0, 0.0, 0.0], [M()]).final, [0, 1, 0], atol=1e-11)
