"""The pictures (outputs.plots): the animation drawn by blitting is the animation drawn whole."""
import pytest

from stratplan import load_robot, plan
from stratplan.outputs.files import drawing_functions
from stratplan.outputs.plots import animation_gif

from conftest import ROBOTS


@pytest.mark.parametrize("name,task", [("hexapod", "straight"), ("unicycle", "parallel_park")])
def test_the_blitted_animation_is_the_whole_redraw_byte_for_byte(name, task):
    robot = load_robot(ROBOTS / f"{name}.yaml")
    result = plan(robot, task)
    fast = animation_gif(result, drawing_functions(robot), frames=12)
    assert fast[:6] == b"GIF89a"
    assert fast == animation_gif(result, drawing_functions(robot), frames=12, redraw=True)
    assert fast == animation_gif(result, drawing_functions(robot), frames=12)  # and the same from run to run
