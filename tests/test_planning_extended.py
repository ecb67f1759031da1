"""The stratified extended system (planning.extended): which fields are merged, and which are not."""
from pathlib import Path

import pytest
from stratplan import load_robot, plan
from stratplan.model import build_robot
from stratplan.planning.selection import extended_system
from stratplan.spec import parse_spec

TWO_FEET = """name: feet
state: [x, y, z, h]
contacts: {A: h}
strata:
  - name: down
    contacts: [A]
    fields:
      u1: [1, 0, 0, 0]
      u2: [0, 1, x, 0]
  - name: up
    fields:
      u1: [1, NEAR, 0, 0]
      u3: [0, 0, 0, 1]
"""


def columns(text):
    robot = build_robot(parse_spec(text, "feet.yaml"))
    strata = robot.strata_around(robot.stratum("down"))
    return [c.label for c in extended_system(robot, strata, {s.name: 2 for s in strata}).columns]


def test_equal_fields_merge_into_the_stratum_with_more_contacts():
    labels = columns(TWO_FEET.replace("NEAR", "0"))
    assert "down:u1" in labels and "up:u1" not in labels  # the same field: owned by the lower stratum


def test_fields_that_differ_slightly_stay_apart():
    for near in ("0.01", "0.001*x", "1e-6"):
        labels = columns(TWO_FEET.replace("NEAR", near))
        assert "down:u1" in labels and "up:u1" in labels, near


def test_a_rank_lost_to_the_size_of_the_fields_is_called_so():
    """Started at phi = 1.57 the trailer's brackets reach 1e13 and its steering field (length 1)
    counts as zero beside them: the message said 'missing directions: phi', the steering field's own
    direction. It now says the rank is lost to scale, which fields drowned, and where to go instead."""
    from stratplan.errors import StratplanError

    robot = load_robot(Path(__file__).resolve().parent / "robots" / "car_trailer_plain.yaml")
    with pytest.raises(StratplanError) as err:
        plan(robot, start={"phi": 1.57}, goal={"y": 0.3})
    text = str(err.value)
    assert "loses rank numerically" in text and "smooth:steer count as zero beside" in text, text
    assert "missing directions: phi" not in text and "farther from the pole" in text


def test_a_rank_lost_to_the_states_units_is_called_so():
    """Found at stop 27: the hexapod with l = 1e30 (its brackets move y 2e30 times as fast as x) was
    refused with 'missing directions: x; phi1; ...', then 'check-controllability at that state:
    controllable there. Choose another path': a contradiction, and a hint that cannot help. Each
    row scaled to 1 spans, so the rank is lost to the state's units, and the message says so."""
    from stratplan.errors import StratplanError

    robot = load_robot(Path(__file__).resolve().parents[1] / "robots" / "hexapod.yaml", params={"l": 1e30})
    with pytest.raises(StratplanError) as err:
        plan(robot, "straight")
    text = str(err.value)
    assert "loses rank numerically" in text and "the state's units" in text and "as fast as x, phi1" in text, text
    assert "missing directions" not in text and "Choose another path" not in text
    assert "controllable there" in text and "rank is lost in floating point" in text
    sane = load_robot(Path(__file__).resolve().parents[1] / "robots" / "hexapod.yaml")
    strata = sane.strata_around(sane.stratum("S12"))
    ext = extended_system(sane, strata, {s.name: 2 for s in strata})
    assert ext.scale_loss(ext.matrix([0.0] * 7)) is None
