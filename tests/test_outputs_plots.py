"""The pictures (outputs.plots): the animation drawn by blitting is the animation drawn whole; the
convergence plot's decades are plain text."""
import numpy as np
import pytest

from stratplan import load_robot, plan
from stratplan.outputs.files import drawing_functions
from stratplan.outputs.plots import _powers_of_ten, animation_gif, plt

from conftest import ROBOTS


@pytest.mark.parametrize("name,task", [("hexapod", "straight"), ("unicycle", "parallel_park")])
def test_the_blitted_animation_is_the_whole_redraw_byte_for_byte(name, task):
    robot = load_robot(ROBOTS / f"{name}.yaml")
    result = plan(robot, task)
    fast = animation_gif(result, drawing_functions(robot), frames=12)
    assert fast[:6] == b"GIF89a"
    assert fast == animation_gif(result, drawing_functions(robot), frames=12, redraw=True)
    assert fast == animation_gif(result, drawing_functions(robot), frames=12)  # and the same from run to run


def test_log_axis_decades_are_plain_text_labels_at_every_decade():
    fig, ax = plt.subplots()
    ax.plot([1, 2], [1e-13, 2e-2])
    ax.set_yscale("log")
    _powers_of_ten(ax.yaxis)
    fig.canvas.draw()
    labels = {t.get_text() for t in ax.get_yticklabels() if t.get_text()}
    plt.close(fig)
    assert labels and not any("$" in s for s in labels)  # no mathtext to parse
    assert "10\u207b\u00b9\u00b2" in labels and "10\u207b\u00b2" in labels  # 10^-12, 10^-2
    plain = str.maketrans("\u207b\u2070\u00b9\u00b2\u00b3\u2074\u2075\u2076\u2077\u2078\u2079", "-0123456789")
    assert all(s.startswith("10") for s in labels)
    exponents = sorted(int(s[2:].translate(plain)) for s in labels)
    assert exponents == list(range(exponents[0], exponents[-1] + 1)) and exponents[0] <= -12 and exponents[-1] >= -2
