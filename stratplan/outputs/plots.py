"""Plots of a plan: the planar path against the desired one, and the states over time by stratum."""
from __future__ import annotations

import io

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

__all__ = ["path_png", "states_png", "gait_png", "convergence_png", "animation_gif", "batch_summary_png",
           "planar_axes"]

_PNG_META = {"Software": None}
#: the animation's resolution and frame rate
GIF_DPI, GIF_FPS = 80, 12


#: strata per column of states.png's legend, and the characters of a name it shows (a longer one is cut
#: in its middle)
STATES_LEGEND_ROWS = 20
STATES_LEGEND_CHARS = 24


def _lay_out(fig, right: float = 1.0) -> None:
    """``fig.tight_layout()`` once (the axes left of ``right``, a fraction of the width), then no
    layout engine at all: tight_layout leaves a placeholder engine behind, and with any engine set
    savefig first walks the whole figure once more (a draw without rendering, ticks and texts
    measured again: 15 % of a plot's time). The pixels are the same."""
    fig.tight_layout(rect=(0.0, 0.0, right, 1.0))
    fig.set_layout_engine(None)


def _png(fig) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, metadata=_PNG_META)
    plt.close(fig)
    return buf.getvalue()


def planar_axes(state) -> tuple[int, int]:
    """Indices of the coordinates named x and y, else the first two."""
    if "x" in state and "y" in state:
        return state.index("x"), state.index("y")
    return 0, min(1, len(state) - 1)


def _desired(result, count=400):
    return np.array([result.problem.path.point(t) for t in np.linspace(0, 1, count)])


def path_png(result) -> bytes:
    state = result.robot.state
    i, j = planar_axes(state)
    want = _desired(result)
    fig, ax = plt.subplots(figsize=(6.4, 5.2))
    ax.plot(want[:, i], want[:, j], "--", color="0.45", lw=1.2, label="desired path")
    ax.plot(result.states[:, i], result.states[:, j], color="C0", lw=1.4, label="replayed trajectory")
    targets = np.array([p.target for p in result.passes]) if result.passes else np.zeros((0, len(state)))
    if len(targets):
        ax.plot(targets[:, i], targets[:, j], "o", ms=3.5, color="C3", label="segment goals")
    ax.plot(*result.problem.start[[i, j]], "ks", ms=5, label="start")
    ax.set_xlabel(state[i])
    ax.set_ylabel(state[j])
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(alpha=0.3)
    ax.set_title(f"{result.robot.name} / {result.problem.task}: final error {result.error:.2e}")
    ax.legend(loc="best", fontsize=8)
    _lay_out(fig)
    return _png(fig)


def states_png(result) -> bytes:
    state = result.robot.state
    n = len(state)
    fig, axes = plt.subplots(n, 1, figsize=(7.5, 1.25 * n + 0.8), sharex=True, squeeze=False)
    axes = axes[:, 0]
    names = [s.name for s in result.robot.strata]
    colours = {name: plt.cm.Pastel1(k % 9) for k, name in enumerate(names)}
    t = 0.0
    spans = []
    for mv in result.moves:
        if spans and spans[-1][2] == mv.stratum and abs(spans[-1][1] - t) < 1e-12:
            spans[-1][1] = t + mv.duration
        else:
            spans.append([t, t + mv.duration, mv.stratum])
        t += mv.duration
    for k, ax in enumerate(axes):
        if spans:
            ax.add_collection(_time_bands(ax, spans, colours), autolim=False)
            ax.update_datalim([(spans[0][0], 0.0), (spans[-1][1], 0.0)], updatey=False)
        ax.plot(result.times, result.states[:, k], color="C0", lw=1.1)
        ax.set_ylabel(state[k])
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel(f"time ({_time_unit(result)})")
    handles = [plt.Rectangle((0, 0), 1, 1, color=colours[nm]) for nm in names if any(s[2] == nm for s in spans)]
    labels = [nm for nm in names if any(s[2] == nm for s in spans)]
    axes[0].set_title(f"{result.robot.name} / {result.problem.task}: states by stratum")
    right = 1.0
    if handles:  # right of the first axes, off the data (inside, it hid the top of x's curve)
        half = (STATES_LEGEND_CHARS - 1) // 2  # a long name cut in its middle: its ends tell strata apart
        labels = [nm if len(nm) <= STATES_LEGEND_CHARS else nm[:half] + "\u2026" + nm[-half:] for nm in labels]
        legend = axes[0].legend(handles, labels, title="stratum", loc="upper left", bbox_to_anchor=(1.01, 1.0),
                                fontsize=7, title_fontsize=7, ncol=-(-len(labels) // STATES_LEGEND_ROWS),
                                borderaxespad=0.0, frameon=False)
        legend.set_in_layout(False)  # its room is kept on the right, not between the axes
        right = max(0.5, right - legend.get_window_extent(fig.canvas.get_renderer()).width / fig.bbox.width - 0.02)
    _lay_out(fig, right)
    return _png(fig)


def _time_bands(ax, spans, colours):
    """The strata's time bands of one axes, full height, as one collection: the pixels of an
    ``axvspan`` per span (the same rectangles, in the same order, with the same interpolated edges)
    at a fifth of the cost."""
    from matplotlib.axis import GRIDLINE_INTERPOLATION_STEPS
    from matplotlib.collections import PatchCollection
    from matplotlib.patches import Rectangle

    rects = []
    for a, b, _ in spans:
        rect = Rectangle((a, 0), b - a, 1)
        rect.get_path()._interpolation_steps = GRIDLINE_INTERPOLATION_STEPS
        rects.append(rect)
    faces = [colours[name] for _, _, name in spans]
    return PatchCollection(rects, facecolors=faces, edgecolors=faces, linewidths=0,
                           transform=ax.get_xaxis_transform(which="grid"))


def _move_spans(result):
    """[(t0, t1, stratum)] per move."""
    t, out = 0.0, []
    for mv in result.moves:
        out.append((t, t + mv.duration, mv.stratum))
        t += mv.duration
    return out


def gait_png(result) -> bytes:
    """The footfall diagram: a bar per contact (named as in the robot file) where it touches, over
    a band showing the stratum of each move."""
    robot = result.robot
    contacts = list(robot.contacts)
    spans = _move_spans(result)
    fig, ax = plt.subplots(figsize=(8, 0.45 * len(contacts) + 1.8))
    names = list(dict.fromkeys(s for _, _, s in spans))
    colours = {name: plt.cm.Pastel1(k % 9) for k, name in enumerate(names)}
    band = len(contacts) + 0.1
    for name in names:  # the strata, as a band under the contacts
        ax.broken_barh([(a, b - a) for a, b, s in spans if s == name], (band, 0.8), color=colours[name], label=name)
    for k, c in enumerate(contacts):
        down = [(a, b - a) for a, b, s in spans if c in robot.stratum(s).contacts]
        ax.broken_barh(down, (k - 0.35, 0.7), color="0.2")
    ax.set_yticks(list(range(len(contacts))) + [band + 0.4])
    ax.set_yticklabels(contacts + ["stratum"])
    ax.invert_yaxis()
    ax.set_xlabel(f"time ({_time_unit(result)}); black: touching")
    ax.set_xlim(0, spans[-1][1] if spans else 1)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.28), ncol=min(6, max(1, len(names))), fontsize=7,
              frameon=False, title="strata")
    ax.set_title(f"{robot.name} / {result.problem.task}: gait")
    _lay_out(fig)
    return _png(fig)


def _time_unit(result) -> str:
    return "moves of unit duration" if all(m.duration == 1.0 for m in result.moves) else "s"


def convergence_png(result) -> bytes:
    """The error after each kept pass against the pass number, a thin line per segment coloured by
    the segment's index (a colour bar when there are several), the tolerance dashed."""
    return _png(convergence_figure(result))


def convergence_figure(result):
    """The figure of :func:`convergence_png` (its axes first in ``fig.axes``)."""
    from matplotlib.collections import LineCollection
    from matplotlib.ticker import MaxNLocator

    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    segments = sorted({p.segment for p in result.passes})
    lines = []
    for seg in segments:
        errs = np.maximum([p.error for p in result.passes if p.segment == seg], 1e-17)
        lines.append(np.column_stack([np.arange(1, len(errs) + 1), errs]))
    longest = max(len(line) for line in lines)
    ax.set_yscale("log")
    if len(segments) == 1:
        ax.plot(lines[0][:, 0], lines[0][:, 1], "o-", ms=3, lw=1, color="C0", label="the segment")
    else:
        norm = plt.Normalize(segments[0], segments[-1])
        collection = LineCollection(lines, cmap="viridis", norm=norm, linewidths=0.8)
        collection.set_array(np.array(segments, dtype=float))
        ax.add_collection(collection)
        ends = np.array([line[-1] for line in lines])
        ax.scatter(ends[:, 0], ends[:, 1], c=segments, cmap="viridis", norm=norm, s=8, zorder=3)
        bar = fig.colorbar(collection, ax=ax)
        bar.set_label("segment")
        bar.locator = MaxNLocator(integer=True)
        bar.update_ticks()
    every = np.concatenate([line[:, 1] for line in lines] + [[result.problem.tol]])
    ax.set_xlim(0.5, longest + 0.5)
    ax.set_ylim(every.min() / 3, every.max() * 3)
    if longest <= 12:  # every pass (MaxNLocator falls back to fractions when few integers are in view)
        ax.set_xticks(range(1, longest + 1))
    else:
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    _powers_of_ten(ax.yaxis)
    ax.axhline(result.problem.tol, color="C3", ls="--", lw=1, label="tol")
    ax.set_xlabel("pass (kept passes of a segment)")
    ax.set_ylabel("error to the segment's goal")
    ax.grid(alpha=0.3)
    ax.set_title(f"{result.robot.name} / {result.problem.task}: convergence ({len(segments)} segment{'s' if len(segments) != 1 else ''})")
    ax.legend(fontsize=7, loc="upper right")
    _lay_out(fig)
    return fig


_SUPERSCRIPT = str.maketrans("-0123456789", "\u207b\u2070\u00b9\u00b2\u00b3\u2074\u2075\u2076\u2077\u2078\u2079")


def _powers_of_ten(axis):
    """Label a log axis at whole decades as plain text (10 with a superscript), not mathtext: each
    mathtext label is parsed again for every figure (about 20 ms a label). No minor ticks: over the
    15 decades of a convergence they are a grey blur, and making them was a third of the figure's time."""
    from matplotlib.ticker import FuncFormatter, LogLocator, NullLocator

    axis.set_major_locator(LogLocator(base=10, numticks=12))
    axis.set_major_formatter(FuncFormatter(lambda v, _: "10" + str(int(round(np.log10(v)))).translate(_SUPERSCRIPT)
                                           if v > 0 else ""))
    axis.set_minor_locator(NullLocator())


def _feet_positions(result, drawing, x):
    """World positions of the contacts for the animation: the robot file's drawing, else a ring."""
    robot = result.robot
    names = list(robot.contacts)
    i, j = planar_axes(robot.state)
    if drawing is not None:
        return [drawing[c](x) for c in names]
    theta = x[robot.state.index("theta")] if "theta" in robot.state else 0.0
    r = 0.08 * max(1e-3, np.ptp(result.states[:, i]) + np.ptp(result.states[:, j]))
    out = []
    for k, _ in enumerate(names):
        a = theta + np.pi / 2 + 2 * np.pi * k / max(1, len(names))
        out.append((x[i] + r * np.cos(a), x[j] + r * np.sin(a)))
    return out


def animation_gif(result, drawing=None, frames: int = 80, redraw: bool = False) -> bytes:
    """A top view of the robot moving along its path; contacts black while touching, open while lifted.
    ``redraw=True`` draws the whole figure at every frame (the slow reference the tests compare with)."""
    robot = result.robot
    i, j = planar_axes(robot.state)
    want = _desired(result)
    fig, ax = plt.subplots(figsize=(5.2, 4.6))
    ax.plot(want[:, i], want[:, j], "--", color="0.6", lw=1)
    trail, = ax.plot([], [], color="C0", lw=1.2)
    body, = ax.plot([], [], "s", color="C0", ms=8)
    heading, = ax.plot([], [], color="C0", lw=2)
    feet_down, = ax.plot([], [], "o", color="k", ms=6)
    feet_up, = ax.plot([], [], "o", mfc="white", mec="C3", ms=6)
    pad = 0.15 * max(1e-3, np.ptp(result.states[:, i]), np.ptp(result.states[:, j]))
    ax.set_xlim(result.states[:, i].min() - pad, result.states[:, i].max() + pad)
    ax.set_ylim(result.states[:, j].min() - pad, result.states[:, j].max() + pad)
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel(robot.state[i])
    ax.set_ylabel(robot.state[j])
    title = ax.set_title("")
    picks = np.unique(np.linspace(0, len(result.times) - 1, frames).astype(int))
    names = list(robot.contacts)
    size = 0.06 * max(1e-3, np.ptp(result.states[:, i]) + np.ptp(result.states[:, j]))
    # the still parts (axes, ticks, the desired path) are drawn once; each frame puts back that
    # picture and draws over it, in the order a full redraw uses (the moving lines, the spines above
    # them, the title), which gives the same pixels as redrawing the whole figure at every frame
    moving = [trail, body, heading, feet_down, feet_up]
    above = [*ax.spines.values(), title]
    fig.set_dpi(GIF_DPI)
    for a in moving + above:
        a.set_visible(False)
    fig.canvas.draw()
    still = fig.canvas.copy_from_bbox(fig.bbox)
    for a in moving + above:
        a.set_visible(True)
    images = []
    try:
        for k in picks:
            x = result.states[k]
            trail.set_data(result.states[: k + 1, i], result.states[: k + 1, j])
            body.set_data([x[i]], [x[j]])
            if "theta" in robot.state:
                th = x[robot.state.index("theta")]
                heading.set_data([x[i], x[i] + size * np.cos(th)], [x[j], x[j] + size * np.sin(th)])
            mv = result.move_of_sample[k]
            stratum = robot.stratum(result.moves[mv].stratum) if mv >= 0 else None
            touching = set(stratum.contacts) if stratum else set(robot.touching(x))
            pos = _feet_positions(result, drawing, x)
            down = [p for c, p in zip(names, pos) if c in touching]
            up = [p for c, p in zip(names, pos) if c not in touching]
            feet_down.set_data([p[0] for p in down], [p[1] for p in down])
            feet_up.set_data([p[0] for p in up], [p[1] for p in up])
            title.set_text(f"{robot.name}: t = {result.times[k]:.0f}" + (f", {stratum.name}" if stratum else ""))
            if redraw:
                fig.canvas.draw()
            else:
                fig.canvas.restore_region(still)
                for a in moving + above:
                    ax.draw_artist(a)
            images.append(np.asarray(fig.canvas.buffer_rgba())[:, :, :3].copy())
    finally:
        plt.close(fig)
    return gif_bytes(images, int(1000 / GIF_FPS))


def gif_bytes(frames, duration_ms: int) -> bytes:
    """Frames (H x W x 3 uint8 arrays) as a looping GIF on one palette: every colour of the frames
    when there are at most 256, else 192 frequent ones and 64 spread out, every other colour mapped to
    its nearest palette colour. The mapping is exact, by a table of all 2^24 colours (PIL's
    own mapping to a palette rounds colours: white becomes 252). One palette for all frames is ten
    times faster than PIL's median cut of each frame, and the file is smaller."""
    from PIL import Image

    codes = [(f[:, :, 0].astype(np.uint32) << 16) | (f[:, :, 1].astype(np.uint32) << 8) | f[:, :, 2] for f in frames]
    seen = np.zeros(1 << 24, bool)
    for c in codes:
        seen[c] = True
    colours = np.flatnonzero(seen)
    def rgb(c):
        return np.stack([(c >> 16) & 255, (c >> 8) & 255, c & 255], axis=-1).astype(np.int64)

    theirs = rgb(colours)
    if len(colours) <= 256:
        palette = colours
    else:
        # the 192 colours with the most pixels in some frame (the flat colours and their commonest
        # edges), then, one at a time, the colour farthest from those chosen (so that a colour with
        # few pixels, the red of a lifted foot's edge, still has a palette colour near it)
        index = np.zeros(1 << 24, np.int32)
        index[colours] = np.arange(len(colours), dtype=np.int32)
        counts = np.zeros(len(colours), np.int64)
        for c in codes:
            np.maximum(counts, np.bincount(index[c].ravel(), minlength=len(colours)), out=counts)
        chosen = list(np.argsort(-counts, kind="stable")[:192])
        far = np.min([((theirs - theirs[k]) ** 2).sum(axis=1) for k in chosen], axis=0)
        while len(chosen) < 256:
            k = int(np.argmax(far))
            chosen.append(k)
            np.minimum(far, ((theirs - theirs[k]) ** 2).sum(axis=1), out=far)
        palette = np.sort(colours[chosen])
    ours = rgb(palette)
    nearest = np.empty(len(colours), np.uint8)
    for k in range(0, len(colours), 2048):  # squared distances, ties to the lower palette index
        nearest[k:k + 2048] = ((theirs[k:k + 2048, None, :] - ours[None]) ** 2).sum(axis=-1).argmin(axis=1)
    table = np.zeros(1 << 24, np.uint8)
    table[colours] = nearest
    flat = ours.astype(np.uint8).ravel().tolist()
    images = []
    for c in codes:
        im = Image.frombytes("P", (c.shape[1], c.shape[0]), table[c].tobytes())
        im.putpalette(flat)
        images.append(im)
    buf = io.BytesIO()
    images[0].save(buf, format="GIF", save_all=True, append_images=images[1:], duration=duration_ms, loop=0)
    return buf.getvalue()


#: the most jobs summary.png names on its axis (and sizes itself for): a bigger batch names every k-th
BATCH_LABELS = 200


def batch_summary_png(rows, jobs) -> bytes:
    """Final error and moves per job of a batch; at most :data:`BATCH_LABELS` jobs named (10,000 named
    jobs took 65 s to draw, after the batch had finished)."""
    ids = [r["id"] for r in rows]
    err = [float(r["error"]) if r.get("error") not in ("", None) else np.nan for r in rows]
    moves = [float(r["moves"]) if r.get("moves") not in ("", None) else 0 for r in rows]
    colours = {"ok": "C2", "not-converged": "C1", "failed": "C3"}
    every = -(-len(ids) // BATCH_LABELS)  # 1 up to BATCH_LABELS jobs
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(max(6, 0.35 * min(len(ids), BATCH_LABELS) + 2), 5.5), sharex=True)
    heights = np.nan_to_num(err, nan=0.0) + 1e-17
    status = [colours.get(r["status"], "0.5") for r in rows]
    if every == 1:
        a1.bar(range(len(ids)), heights, color=status)
        a2.bar(range(len(ids)), moves, color="C0")
    else:  # thinner than a pixel each: one line per job (20,000 bars took 10 s)
        a1.vlines(range(len(ids)), 1e-17, heights, colors=status, lw=0.8)
        a2.vlines(range(len(ids)), 0, moves, colors="C0", lw=0.8)
        a2.set_ylim(bottom=0)
        a2.set_xlim(-1, len(ids))
    a1.set_yscale("log")
    a1.set_ylabel("final error")
    a1.set_title("batch: green ok, orange not converged, red failed")
    a2.set_ylabel("moves")
    a2.set_xticks(range(0, len(ids), every))
    a2.set_xticklabels(ids[::every], rotation=60, ha="right", fontsize=7)
    if every > 1:
        a2.set_xlabel(f"job ({len(ids)} jobs, one in {every} named)")
    _lay_out(fig)
    return _png(fig)
