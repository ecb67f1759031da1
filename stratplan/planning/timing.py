"""Controls a robot can execute: the time profile of each move, real durations from input limits, the
sampled input signal, and the control effort.

A move drives one input of its stratum, x' = u(s) g(x) for 0 <= s <= T, so its flow depends only on
the integral of u: the planner's moves (unit duration, input = the integral A) can be given any
duration and profile with the same end state. With ``a = A / T`` (the move's mean input, the value
written in controls.csv):

* ``constant``: u(s) = a;
* ``smooth``: u(s) = a (1 - cos(2 pi s / T)): it starts and ends at 0 with zero slope, peaks at 2a.

The state along a smooth move at time s is the state of the constant move at
tau(s) = s - (T / 2 pi) sin(2 pi s / T) (the same integral of u so far).

Durations: T = max(move_duration, peak |a| / limit) for an input with a limit (peak 1 for constant,
2 for smooth), so |u(s)| never exceeds the limit; the plan's total time is in real seconds.
"""
from __future__ import annotations

import math
import numbers
from dataclasses import replace

import numpy as np

from ..errors import UsageError
from ..model.flows import profile_time
from ..replay import move_inputs

__all__ = ["PROFILES", "PEAK", "time_moves", "profile_time", "input_value", "sample_inputs", "effort",
           "MAX_INPUT_SAMPLES", "MAX_RATE", "check_rate"]

#: the most rows of a sampled input signal (inputs.csv): 1 kHz for 1000 s, about 50 MB (the hexapod's
#: 88 s at 100 kHz had written 390 MB with 1.2 GB of memory, a long plan would fill the disk)
MAX_INPUT_SAMPLES = 1_000_000
#: the highest sampling rate of inputs.csv, Hz
MAX_RATE = 100_000


def check_rate(rate) -> float:
    """``--rate`` (or ``write_outputs(rate=...)``) as a float, checked: a positive number of samples
    per second, at most :data:`MAX_RATE` (from a notebook, -1 wrote a file and NaN raised)."""
    if isinstance(rate, bool) or not isinstance(rate, numbers.Real) or not 0 < rate <= MAX_RATE:
        raise UsageError(f"--rate must be a positive number of samples per second, at most {MAX_RATE} "
                         f"(got {rate!r})")
    return float(rate)

PROFILES = ("constant", "smooth")
#: the largest |u| of a move over its mean input
PEAK = {"constant": 1.0, "smooth": 2.0}
#: the integral of u^2 over a move, over a^2 T
SQUARE = {"constant": 1.0, "smooth": 1.5}


def time_moves(moves, profile: str = "constant", input_limits: dict | None = None, move_duration: float = 1.0):
    """The moves with their durations stretched to respect the input limits and their profile set;
    each keeps its integral (duration x amplitude), so the end state does not change. With the
    defaults (constant, no limits, duration 1) the moves are returned as they are."""
    if profile not in PROFILES:
        raise ValueError(profile)
    limits = input_limits or {}
    if profile == "constant" and not limits and move_duration == 1.0:
        return list(moves)
    out = []
    for mv in moves:
        integral = mv.amplitude * mv.duration
        T = move_duration
        limit = limits.get(mv.input)
        if limit is not None and integral != 0:
            T = max(T, PEAK[profile] * abs(integral) / limit)
        out.append(replace(mv, amplitude=integral / T, duration=T, profile=profile))
    return out


def input_value(profile: str, a: float, s, T: float):
    """u(s) of a move with mean input a over [0, T]."""
    s = np.asarray(s, dtype=float)
    if profile == "constant":
        return np.full_like(s, a)
    return a * (1 - np.cos(2 * math.pi * s / T))


def sample_inputs(moves, inputs, rate: float):
    """(t, U): the inputs at t = 0, 1/rate, ... up to the plan's end; U has a column per input, 0
    for the inputs a move does not drive, and all 0 at and after the end."""
    rate = check_rate(rate)
    starts = np.cumsum([0.0] + [m.duration for m in moves])
    total = starts[-1]
    count = math.floor(total * rate + 1e-9) + 1
    if count > MAX_INPUT_SAMPLES:
        raise UsageError(f"--rate {rate:g} Hz over the plan's {total:g} s is {count} samples, more than "
                         f"{MAX_INPUT_SAMPLES}; give --rate {_round_down(MAX_INPUT_SAMPLES / total)} or less")
    t = np.arange(0, count) / rate
    U = np.zeros((len(t), len(inputs)))
    # the samples of move k, starts[k] <= t < starts[k + 1], are one run of rows (t ascends)
    first = np.searchsorted(t, starts, side="left")
    for k, mv in enumerate(moves):
        rows = np.arange(first[k], first[k + 1])
        if len(rows):
            for name, value in move_inputs(mv):
                U[rows, inputs.index(name)] = input_value(getattr(mv, "profile", "constant"), value,
                                                          t[rows] - starts[k], mv.duration)
    return t, U


def _round_down(value: float) -> str:
    """value rounded down to 3 significant digits (a rate that surely fits), as text."""
    step = 10.0 ** (math.floor(math.log10(value)) - 2)
    return f"{math.floor(value / step) * step:.3g}"


def effort(moves) -> float:
    """The integral of |u|^2 over the plan."""
    return float(sum(SQUARE[getattr(m, "profile", "constant")] * sum(v * v for _, v in move_inputs(m)) * m.duration
                     for m in moves))
