"""Plots of a plan: the planar path against the desired one, and the states over time by stratum."""
from __future__ import annotations

import io

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

__all__ = ["path_png", "states_png", "planar_axes"]

_PNG_META = {"Software": None}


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
    fig.tight_layout()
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
        for a, b, name in spans:
            ax.axvspan(a, b, color=colours[name], lw=0)
        ax.plot(result.times, result.states[:, k], color="C0", lw=1.1)
        ax.set_ylabel(state[k])
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("time (moves of unit duration)")
    handles = [plt.Rectangle((0, 0), 1, 1, color=colours[nm]) for nm in names if any(s[2] == nm for s in spans)]
    labels = [nm for nm in names if any(s[2] == nm for s in spans)]
    if handles:
        axes[0].legend(handles, labels, title="stratum", loc="upper right", fontsize=7, ncol=len(labels))
    axes[0].set_title(f"{result.robot.name} / {result.problem.task}: states by stratum")
    fig.tight_layout()
    return _png(fig)
