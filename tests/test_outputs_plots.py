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


def decoded(gif: bytes):
    import io

    from PIL import Image, ImageSequence

    return [np.asarray(f.convert("RGB"), dtype=int) for f in ImageSequence.Iterator(Image.open(io.BytesIO(gif)))]


def test_a_gif_of_few_colours_is_lossless_and_of_many_maps_each_to_its_nearest():
    from stratplan.outputs.plots import gif_bytes

    rng = np.random.default_rng(3)
    flat = [(255, 255, 255), (31, 119, 180), (214, 39, 40), (0, 0, 0)]
    few = [np.array(flat, np.uint8)[rng.integers(0, 4, size=(30, 40))] for _ in range(5)]
    assert [np.array_equal(a, f) for a, f in zip(decoded(gif_bytes(few, 80)), few)] == [True] * 5
    many = [rng.integers(0, 256, size=(24, 32, 3)).astype(np.uint8) for _ in range(4)]  # ~3000 colours
    many[2][:12, :, :] = (214, 39, 40)  # a flat colour must stay exact
    gif = gif_bytes(many, 80)
    assert gif == gif_bytes(many, 80)  # the same bytes from run to run
    frames = decoded(gif)
    palette = np.unique(np.concatenate([f.reshape(-1, 3) for f in frames]), axis=0)
    assert len(palette) <= 256 and np.all(frames[2][:12] == (214, 39, 40))
    for got, want in zip(frames, many):
        d = ((want.reshape(-1, 1, 3).astype(int) - palette[None]) ** 2).sum(axis=-1)
        assert np.array_equal(((got.reshape(-1, 3) - want.reshape(-1, 3)) ** 2).sum(axis=1), d.min(axis=1))


@pytest.mark.parametrize("name,task", [("hexapod", "straight"), ("car_trailer", "sideways")])
def test_the_animation_is_faithful_and_smaller_than_a_palette_per_frame(name, task, monkeypatch):
    import io

    import stratplan.outputs.plots as plots
    from PIL import Image

    rendered = {}
    real = plots.gif_bytes

    def spy(frames, duration):
        rendered["frames"] = frames
        return real(frames, duration)

    monkeypatch.setattr(plots, "gif_bytes", spy)
    robot = load_robot(ROBOTS / f"{name}.yaml")
    gif = animation_gif(plan(robot, task), drawing_functions(robot))
    # the GIF writer merges a frame identical to the one before it into that one (the trailer's
    # steering does not show in its drawing: two such frames in its 44 moves of stop 37)
    frames = [f for k, f in enumerate(rendered["frames"]) if k == 0 or not np.array_equal(f, rendered["frames"][k - 1])]
    got = decoded(gif)
    assert len(got) == len(frames)
    worst = max(int(np.abs(g - f.astype(int)).max()) for g, f in zip(got, frames))
    assert worst <= 16  # measured: at most 10 on the library's tasks (PIL's median cut per frame: up to 73)
    pil = [Image.fromarray(f) for f in frames]  # what the animation was before: PIL's palette per frame
    buf = io.BytesIO()
    pil[0].save(buf, format="GIF", save_all=True, append_images=pil[1:], duration=83, loop=0)
    assert len(gif) <= len(buf.getvalue())


@pytest.mark.parametrize("passes, segments", [(1, 1), (3, 1), (57, 1), (2, 80)])
def test_the_convergence_pass_axis_has_whole_passes_only(passes, segments):
    """One pass showed ticks at 0.5, 0.6, ... 1.5 (MaxNLocator's fallback with one integer in view)."""
    from types import SimpleNamespace

    from stratplan.outputs.plots import convergence_figure

    records = [SimpleNamespace(segment=s, error=10.0 ** -(k + s % 3)) for s in range(1, segments + 1)
               for k in range(passes)]
    result = SimpleNamespace(passes=records, problem=SimpleNamespace(tol=1e-6, task="t"), robot=SimpleNamespace(name="r"))
    fig = convergence_figure(result)
    ax = fig.axes[0]
    lo, hi = ax.get_xlim()
    ticks = [t for t in ax.get_xticks() if lo <= t <= hi]
    plt.close(fig)
    assert ticks and all(float(t).is_integer() and 1 <= t <= passes for t in ticks), ticks
    if passes <= 12:
        assert ticks == list(range(1, passes + 1))
    assert ax.get_title().endswith(f"({segments} segment{'s' if segments > 1 else ''})")


@pytest.mark.parametrize("name,task", [("hexapod", "straight"), ("biped", "step_aside"), ("octopod", None)])
def test_each_png_is_the_picture_of_the_plain_matplotlib_calls(name, task, monkeypatch):
    """Two shortcuts must not change a pixel: plots._lay_out drops the layout engine that
    tight_layout leaves (savefig would walk the figure once more), and states.png draws the strata's
    time bands of an axes as one collection (plots._time_bands) instead of an axvspan per span."""
    from matplotlib.collections import PatchCollection

    from stratplan.outputs import plots

    robot = load_robot(ROBOTS / f"{name}.yaml")
    result = plan(robot, task or next(iter(robot.tasks)))
    drawings = ("path_png", "states_png", "gait_png", "convergence_png")
    fast = {d: getattr(plots, d)(result) for d in drawings}

    def axvspans(ax, spans, colours):
        for a, b, stratum in spans:
            ax.axvspan(a, b, color=colours[stratum], lw=0)
        return PatchCollection([])

    monkeypatch.setattr(plots, "_lay_out", lambda fig, right=1.0: fig.tight_layout(rect=(0.0, 0.0, right, 1.0)))
    monkeypatch.setattr(plots, "_time_bands", axvspans)
    assert all(fast[d] == getattr(plots, d)(result) for d in drawings)


@pytest.mark.parametrize("count", [150, 10_000])
def test_the_batch_summary_names_at_most_200_jobs(count, monkeypatch):
    """A sweep of 10,000 jobs drew 20,000 bars and named every job: 65 s of drawing after the batch
    had finished. Up to 200 jobs it is the bar chart it was; beyond, a line per job and one name in k."""
    from stratplan.outputs import plots

    rows = [{"id": f"j{i}", "status": ("ok", "failed", "not-converged")[i % 3], "error": "" if i % 3 == 1 else "1e-9",
             "moves": "" if i % 3 == 1 else str(i % 40)} for i in range(count)]
    monkeypatch.setattr(plots, "_png", lambda fig: fig)
    fig = plots.batch_summary_png(rows, None)
    errors, moves = fig.axes
    names = [t.get_text() for t in moves.get_xticklabels()]
    every = -(-count // plots.BATCH_LABELS)
    assert names == [r["id"] for r in rows][::every] and len(names) <= plots.BATCH_LABELS
    assert len(errors.patches) == (count if every == 1 else 0)  # bars, or lines
    assert moves.get_xlim()[1] >= count - 1
    plt.close(fig)


@pytest.mark.parametrize("name,goal", [("hexapod", None), ("octopod", {"x": 0.2})])
def test_the_strata_key_of_states_png_sits_right_of_the_axes(name, goal, monkeypatch):
    """(stop 42) The key of the strata sat inside the first axes, over the top of x's curve; above
    them, nine strata of the octopod ran into the title. It is now right of the first axes, inside
    the figure, and the axes keep their heights (tight_layout does not make room for it between
    them)."""
    from stratplan.outputs import plots

    robot = load_robot(ROBOTS / f"{name}.yaml")
    result = plan(robot, "ellipse_rotating" if goal is None else None, goal=goal)
    figures = []
    monkeypatch.setattr(plots, "_png", lambda fig: figures.append(fig) or b"")
    plots.states_png(result)
    fig = figures[0]
    renderer = fig.canvas.get_renderer()
    legend = fig.axes[0].get_legend()
    key, first = legend.get_window_extent(renderer), fig.axes[0].get_window_extent(renderer)
    assert key.x0 >= first.x1 and key.x1 <= fig.bbox.x1 and key.y1 <= fig.bbox.y1
    assert len(legend.get_texts()) == len({m.stratum for m in result.moves})
    heights = [ax.get_window_extent(renderer).height for ax in fig.axes]
    assert max(heights) - min(heights) < 1.0
    gaps = [a.get_window_extent(renderer).y0 - b.get_window_extent(renderer).y1 for a, b in zip(fig.axes, fig.axes[1:])]
    assert max(gaps) < 2 * min(gaps) + 5
    plt.close(fig)


def test_long_stratum_names_are_cut_in_their_middle_in_the_key(tmp_path, monkeypatch):
    """(stop 42) Stratum names may be 64 characters long: the key took two thirds of the width and
    left the curves a third. A name over 24 characters is shown cut in its middle (its ends, which
    tell the strata apart here, kept), and the axes keep at least half the width."""
    import re

    from stratplan.outputs import plots

    text = (ROBOTS / "hexapod.yaml").read_text()
    for name in ("S12", "S1", "S2"):
        text = re.sub(rf"\b{name}\b", "S" + "q" * 60 + name[1:], text)
    (tmp_path / "long.yaml").write_text(text)
    result = plan(load_robot(tmp_path / "long.yaml", cache=False), "straight")
    figures = []
    monkeypatch.setattr(plots, "_png", lambda fig: figures.append(fig) or b"")
    plots.states_png(result)
    fig = figures[0]
    labels = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert len(set(labels)) == 3 and all(len(t) <= 24 and "\u2026" in t for t in labels), labels
    assert {t[-2:] for t in labels} == {"12", "q1", "q2"}
    renderer = fig.canvas.get_renderer()
    assert fig.axes[0].get_window_extent(renderer).x1 >= 0.5 * fig.bbox.width
    assert fig.axes[0].get_legend().get_window_extent(renderer).x1 <= fig.bbox.x1
    plt.close(fig)
