"""A mutation campaign, run by hand before a release (not in CI): plant one fault at a time in the
algebra, the move synthesis, the coordinates, the replay and the problem set-up, run the tests that
should catch it, and count the mutants they kill. docs/testing.md has the last run and explains every
survivor.

    python tests/mutation_campaign.py              # every mutant (161): about four hours on two cores
    python tests/mutation_campaign.py moves lie    # only mutants whose name contains a word

Each mutant is applied to a copy of the repository (the working tree is never touched), which the
tests then import first on sys.path. A mutant is *killed* when the tests fail with it (or take over twice as long as the clean run, and
at least four minutes: a plan that no longer converges runs into its time limit).
"""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TESTS = ["tests/test_analysis.py", "tests/test_planning_extended.py", "tests/test_lie_algebra.py", "tests/test_lie_coordinates.py", "tests/test_lie_brackets.py",
         "tests/test_planning_moves.py", "tests/test_planning_planner.py", "tests/test_model_flows.py",
         "tests/test_replay.py", "tests/test_planning_transitions.py", "tests/test_robots.py",
         "tests/test_planning_refinement.py", "tests/test_planning_polish.py", "tests/test_planning_timing.py",
         "tests/test_spec_expressions.py", "tests/test_model_cache.py", "tests/test_cli.py",
         "tests/test_spec_reader.py", "tests/test_spec_templates.py", "tests/test_model_robot.py",
         "tests/test_planning_detours.py", "tests/test_planning_shooting.py"]

#: (name, file, the text replaced, its replacement): each a fault a plausible bug would make
MUTANTS = [
    ("lie: Hall rule < for <=", "stratplan/lie/algebra.py", "bj.left <= bi.index", "bj.left < bi.index"),
    ("lie: bracket of expansions reversed", "stratplan/lie/algebra.py",
     "return np.outer(x, y).ravel() - np.outer(y, x).ravel()", "return np.outer(y, x).ravel() - np.outer(x, y).ravel()"),
    ("lie: Witt without Moebius", "stratplan/lie/algebra.py", "total += _moebius(e) * m ** (d // e)", "total += m ** (d // e)"),
    ("lie: structure constants rounded", "stratplan/lie/algebra.py", "c[np.abs(c) < 1e-12] = 0.0", "c[np.abs(c) < 0.3] = 0.0"),
    ("lie: exp without factorials", "stratplan/lie/tensor.py", "out = out + power / factorial(n)", "out = out + power / n"),
    ("lie: log without alternating signs", "stratplan/lie/tensor.py", "(1.0 if n % 2 else -1.0) * power / n", "power / n"),
    ("lie: move group element a^d/d", "stratplan/lie/tensor.py", "a**d / factorial(d)", "a**d / d"),
    ("lie: product order swapped", "stratplan/lie/tensor.py", "weights=x[a_idx[:c]] * y[b_idx[:c]]",
     "weights=y[a_idx[:c]] * x[b_idx[:c]]"),
    ("lie: M(h) with Ad(e^{+h})", "stratplan/lie/coordinates.py", "q = q @ self.Ad_exp(j, -h[j])", "q = q @ self.Ad_exp(j, h[j])"),
    ("lie: batched rates without 1/p", "stratplan/lie/coordinates.py", "term = (term @ self._adT[j]) * (h / p)[:, None]",
     "term = (term @ self._adT[j]) * h[:, None]"),
    ("lie: Ad series without 1/p", "stratplan/lie/coordinates.py", "term = term @ a / p", "term = term @ a"),
    ("lie: backward product in forward order", "stratplan/lie/coordinates.py",
     "for i in reversed(range(self.dim)):\n            if h[i]:", "for i in range(self.dim):\n            if h[i]:"),
    ("lie: vector-field bracket sign", "stratplan/lie/brackets.py", "out.append(sympy.expand(a - b))",
     "out.append(sympy.expand(b - a))"),
    ("lie: zero test too loose", "stratplan/lie/brackets.py", "value = value if _value(e, x, p, 60) > ZERO_DROP * value else 0.0",
     "value = value if value > 1e-10 else 0.0"),
    ("moves: no inverse word for negative coefficients", "stratplan/planning/moves.py",
     "return w if sign * c > 0 else invert_word(w)", "return w if sign * c > 0 or mirror is None else invert_word(w)"),
    ("moves: commutator in the wrong order", "stratplan/planning/moves.py",
     "return p + q + invert_word(p) + invert_word(q)", "return p + q + invert_word(q) + invert_word(p)"),
    ("moves: the odd root's sign left out of the sign rule", "stratplan/planning/moves.py",
     "sign = np.sign(a) ** algebra.basis[index].degree", "sign = 1.0"),
    ("moves: a turned word keeps the sign it turned", "stratplan/planning/moves.py",
     "sign *= leaf_product(algebra.basis, index, [-1.0 if f else 1.0 for f in mirror])", "sign *= 1.0"),
    ("moves: the orientation nearer the bound kept", "stratplan/planning/moves.py",
     "best = mirrored if excursion(mirrored, weights, room) < excursion(word, weights, room) else word",
     "best = mirrored if excursion(mirrored, weights, room) > excursion(word, weights, room) else word"),
    ("moves: the room where the pass starts, not where each word does", "stratplan/planning/moves.py",
     "moved = float(sum(weights[g] * a for word in words for g, a in word))", "moved = 0.0"),
    ("excursions: which way a field moves the quantity dropped", "stratplan/planning/excursions.py",
     "out.append(rate if np.isfinite(rate)", "out.append(abs(rate) if np.isfinite(rate)"),
    ("excursions: the blocks kept in the planned order", "stratplan/planning/excursions.py",
     "return best if beyond(best) < beyond(planned) - BETTER else planned", "return planned"),
    ("excursions: the order judged by the upper bounds alone", "stratplan/planning/excursions.py",
     "worst = max(worst, value + high - up, -down - (value + low))", "worst = max(worst, value + high - up)"),
    ("excursions: the order judged by the guarded quantity alone", "stratplan/planning/planner.py",
     "order_blocks(ext.robot, x0, (guard, *bounds), blocks)", "order_blocks(ext.robot, x0, (guard,), blocks)"),
    ("moves: no cyclic turns of a commutator", "stratplan/planning/moves.py",
     "    if d == 2 and excursion(best, weights, room) > CLOSE:", "    if False:"),
    ("moves: only the turn by two moves", "stratplan/planning/moves.py",
     "for k in range(len(best))], key=", "for k in (0, 2)], key="),
    ("moves: the flows in the planned order", "stratplan/planning/moves.py",
     "        flows = order_flows(flows, weights, _room_after(weights, room, word))", "        pass"),
    ("moves: the flows ordered by the upper bound alone", "stratplan/planning/moves.py",
     "uses = [max((value + weights[g] * a) / room[1], -(value + weights[g] * a) / room[0])",
     "uses = [max((value + weights[g] * a) / room[1], 0.0)"),
    ("extended: the minimum norm over every degree", "stratplan/planning/extended.py",
     "vs = graded_inputs(Es, Xdot, degrees, vs, S[:, 0])", "vs = vs"),
    ("extended: only degree 1 tried", "stratplan/planning/extended.py",
     "for level in reversed(levels[:-1]):", "for level in levels[:1]:"),
    ("extended: a lower degree taken without its residual", "stratplan/planning/extended.py",
     "        if not np.all(residual <= size):  # NaN fails too", "        if False:"),
    ("spec: ^ left to Python (exclusive or)", "stratplan/spec/expressions.py",
     'source.append("**" if ch == "^" else ch)', "source.append(ch)"),
    ("spec: an operator's error at its left operand", "stratplan/spec/expressions.py",
     '"operator not allowed (use + - * / ** or ^)", self.operator_offset(node))', '"operator not allowed (use + - * / ** or ^)")'),
    ("cli: a repeated option keeps its last value", "cli/main.py",
     'return ",".join(values) if values else None', "return values[-1] if values else None"),
    ("planner: the time limit counts from the walk's start", "stratplan/planning/planner.py",
     "new_moves, seconds, started=t)", "new_moves, seconds)"),
    ("cache: an unevaluated product stored", "stratplan/model/cache.py",
     "(e.is_Mul and len(e.args) == 2 and any(a.is_Add for a in e.args)", "False and (e.is_Mul and len(e.args) == 2 and any(a.is_Add for a in e.args)"),
    ("cache: a symbol of the robot's name stored", "stratplan/model/cache.py",
     "if symbols.get(e.name) != e:", "if e.name not in symbols:"),
    ("cache: a key's memo by its first part", "stratplan/model/cache.py",
     "k = value if symbols is None and isinstance(value, tuple) else", "k = value[:1] if symbols is None and isinstance(value, tuple) else"),
    ("analysis: the distinct entries put back transposed", "stratplan/analysis.py",
     "for e in entries(matrix)]).reshape(matrix.shape)",
     "for e in entries(matrix)]).reshape(matrix.shape[::-1]).T"),
    ("detours: no free coordinates", "stratplan/planning/detours.py",
     "            free.append(k)\n", "            pass\n"),
    ("detours: the span tested at the start alone", "stratplan/planning/detours.py",
     "points = [x] + list(x + NEAR", "points = [x] + 0 * list(x + NEAR"),
    ("detours: the candidates with the least room first", "stratplan/planning/detours.py",
     "for values in (middle, zero, end[free], x[free]):", "for values in (x[free], end[free], zero, middle):"),
    ("detours: a detour taken that probes no better", "stratplan/planning/detours.py",
     "best, found = BETTER * straight, None", "best, found = np.inf, None"),
    ("shooting: the field of a move taken where it starts", "stratplan/planning/shooting.py",
     "(states[k + 1][None, :])[0]", "(states[k][None, :])[0]"),
    ("shooting: the moves that lift or lower a foot corrected too", "stratplan/planning/shooting.py",
     "if np.abs(values[k + 1] - values[k]).max(initial=0.0) <= scale]", "]"),
    ("refinement: a detour's legs carry the last aim", "stratplan/planning/refinement.py",
     "self.radius, self.jacobian, self.correction = np.inf, None, None", "self.radius = np.inf"),
    ("refinement: no probe again at shorter steps", "stratplan/planning/refinement.py",
     "REPROBE = 8.0", "REPROBE = 1e300"),
    ("refinement: no detour on short steps", "stratplan/planning/endings.py",
     "short = 0 < step <= WEAK_STEP * walk.length", "short = False"),
    ("refinement: no retreat from a bound", "stratplan/planning/refinement.py",
     "if kept is None and final and att.limit is not None and e0", "if False and final and att.limit is not None and e0"),
    ("excursions: the retreat lands on the bound", "stratplan/planning/excursions.py",
     "x[k], target[k] = max(x[k], low + margin), max(target[k], low + margin)",
     "x[k] = max(x[k], low + margin)"),
    ("refinement: the retreat's margin without the bracket moves' size", "stratplan/planning/excursions.py",
     "2 * over + np.sqrt(e0))", "2 * over + e0)"),
    ("shooting: no wider gate after a corrected pass", "stratplan/planning/refinement.py",
     "ratio = SHOT_RATIO_AFTER if self.shooting == seg else SHOT_RATIO", "ratio = SHOT_RATIO"),
    ("shooting: the steps rejected before a corrected pass still cap it", "stratplan/planning/refinement.py",
     "                self.rejected_step = np.inf  # the steps", "                pass  # the steps"),
    ("shooting: the wider gate after any corrected pass", "stratplan/planning/refinement.py",
     "wide = shot and att.error >= 0.5 * SHOT_RATIO * max(e0, step)", "wide = shot"),
    ("shooting: steps in amplitudes, not distances", "stratplan/planning/shooting.py",
     "lengths = _field_lengths(robot, states, moves, free)", "lengths = np.ones(len(free))"),
    ("shooting: no correction of the moves first", "stratplan/planning/refinement.py",
     "return final and seg == self.segments and self._may_shoot", "return False and self._may_shoot"),
    ("shooting: the moves corrected first in every segment", "stratplan/planning/refinement.py",
     "return final and seg == self.segments and self._may_shoot", "return final and self._may_shoot"),
    ("shooting: the last pass corrected first only with no aim Jacobian known", "stratplan/planning/refinement.py",
     "return final and seg == self.segments and self._may_shoot",
     "return final and seg == self.segments and self.jacobian is None and self._may_shoot"),
    ("shooting: a converging correction cut off at its first budget", "stratplan/planning/shooting.py",
     "SHOT_REPLAYS_CONVERGING = 20", "SHOT_REPLAYS_CONVERGING = 12"),
    ("shooting: any step kept counts as converging", "stratplan/planning/shooting.py",
     "converging = new * CONVERGING <= miss", "converging = new < miss"),
    ("excursions: a guard that helped is forgotten", "stratplan/planning/excursions.py",
     "        walk.guard = guard\n", "        pass\n"),
    ("moves: graded correction stops a degree early", "stratplan/planning/moves.py",
     "for d in range(2, algebra.k + 1):", "for d in range(2, algebra.k):"),
    ("moves: residuals ignored below 1e-3", "stratplan/planning/moves.py", "RESIDUAL_TOL = 1e-13", "RESIDUAL_TOL = 1e-3"),
    ("moves: merge overwrites", "stratplan/planning/moves.py", "out[-1][1] += a", "out[-1][1] = a"),
    ("moves: factors in forward order", "stratplan/planning/moves.py",
     "for i in reversed(range(algebra.dim)):\n        # leading", "for i in range(algebra.dim):\n        # leading"),
    ("extended: square solve transposed", "stratplan/planning/extended.py",
     'return np.einsum("kij,kj->ki", Einv, Xdot)', 'return np.einsum("kji,kj->ki", Einv, Xdot)'),
    ("extended: rank test lax", "stratplan/planning/extended.py", "RANK_RTOL = 1e-8", "RANK_RTOL = 1e-30"),
    ("extended: equal fields too loose", "stratplan/planning/relations.py",
     "<= 1e-10 * (np.abs(mine).max() + np.abs(mine))[:, :, None]", "<= 1e-1 * (np.abs(mine).max() + np.abs(mine))[:, :, None]"),
    ("extended: relation pivots too strict", "stratplan/planning/relations.py", "if sv[-1] > 1e-9 * sv[0]:",
     "if sv[-1] > 1e-1 * sv[0]:"),
    ("extended: inputs on every degree", "stratplan/planning/extended.py",
     "            if self.rank_failure(path, degree=d) is None:\n                return d",
     "            if self.rank_failure(path, degree=d) is None:\n                return None"),
    ("coordinates: one Picard sweep short", "stratplan/planning/coordinates.py", "for _ in range(alg.k):",
     "for _ in range(alg.k - 1):"),
    ("coordinates: h at the wrong node", "stratplan/planning/coordinates.py", "out.append(H[-1].copy())",
     "out.append(H[-2].copy())"),
    ("planner: amplitudes negated", "stratplan/planning/planner.py", "blocks.append([(*gens[mv.generator], float(mv.amplitude)) for mv in moves])",
     "blocks.append([(*gens[mv.generator], -float(mv.amplitude)) for mv in moves])"),
    ("paths: shift grows instead of fading", "stratplan/planning/paths.py",
     "return self.path.point(self.t0 + s * (self.t1 - self.t0)) + (1 - s) * self.offset",
     "return self.path.point(self.t0 + s * (self.t1 - self.t0)) + s * self.offset"),
    ("paths: straight velocity reversed", "stratplan/planning/paths.py",
     "    def velocity(self, t):\n        return self.q - self.p", "    def velocity(self, t):\n        return self.p - self.q"),
    ("refinement: passes kept when worse", "stratplan/planning/refinement.py", "CONTRACTION = 0.5", "CONTRACTION = 5.0"),
    ("refinement: a kept pass loses its last move", "stratplan/planning/refinement.py",
     "        self.moves.extend(att.moves)\n", "        self.moves.extend(att.moves[:-1])\n"),
    ("refinement: limits not checked", "stratplan/planning/refinement.py", "if bad is not None:\n            k, what",
     "if False:\n            k, what"),
    ("refinement: best prefix is the worst", "stratplan/planning/planner.py", "best = int(np.argmin(errors))",
     "best = int(np.argmax(errors))"),
    ("aiming: Broyden update sign", "stratplan/planning/aiming.py", "J = J + np.outer((F_new - F) - J @ s, s)",
     "J = J - np.outer((F_new - F) - J @ s, s)"),
    ("transitions: lowering the wrong way", "stratplan/planning/transitions.py", "a = -c0 / rate",
     "a = c0 / rate"),
    ("problem: unnamed goal coordinates zeroed", "stratplan/planning/problem.py", "        x1 = x0.copy()\n        for k, e in goal_v.items():",
     "        x1 = np.zeros(robot.n)\n        for k, e in goal_v.items():"),
    ("problem: aims halfway to the goal", "stratplan/planning/problem.py",
     'x1[robot.state.index(k)] = _numeric(e, origin(k, goal, "goal"))', 'x1[robot.state.index(k)] = 0.5 * _numeric(e, origin(k, goal, "goal"))'),
    ("replay: keeps the state before the move", "stratplan/replay.py", "x = xs[-1].copy()", "x = xs[0].copy()"),
    ("replay: moves a little short", "stratplan/replay.py", "xs = flow.flow(x, u, dur, ts) if flow is not None else None",
     "xs = flow.flow(x, u * (1 - 1e-9), dur, ts) if flow is not None else None"),
    ("replay: contacts not checked", "stratplan/replay.py", "if check_contacts and stratum.contacts:", "if False:"),
    ("flows: Picard stops early", "stratplan/model/flows.py", "limit = 2e-15 * (1.0 + _largest(np.abs(Y), None))",
     "limit = 1e-7 * (1.0 + _largest(np.abs(Y), None))"),
    ("flows: a block of one stops early", "stratplan/model/flows.py",
     "limit = 2e-15 * (1.0 + _largest(np.abs(P), None))", "limit = 1e-7 * (1.0 + _largest(np.abs(P), None))"),
    ("flows: a block of one's Newton step without its integrating factor", "stratplan/model/flows.py",
     "E = np.exp(D @ QT)", "E = np.ones(N)"),
    ("flows: a block of one's Newton step with the derivative's sign turned", "stratplan/model/flows.py",
     "Y = P + E * ((D * R / E) @ QT)", "Y = P - E * ((D * R / E) @ QT)"),
    ("flows: a cascade sweep short", "stratplan/model/flows.py", "for _ in range(self.structure.depth + 1):",
     "for _ in range(self.structure.depth):"),
    ("polish: kept above tol", "stratplan/planning/polish.py", "if worst <= problem.tol:",
     "if worst <= 1e6 * problem.tol:"),
    ("polish: targets shifted the wrong way", "stratplan/planning/polish.py",
     "aim = {seg: aim[seg] - misses[seg] for seg in targets}", "aim = {seg: aim[seg] + misses[seg] for seg in targets}"),
    ("polish: kept with more effort", "stratplan/planning/polish.py", "if eff >= before:", "if eff >= 1e9 * before:"),
    ("polish: limits not checked", "stratplan/planning/polish.py", "bad = robot.limit_violation(rep.states, problem.limits)",
     "bad = None"),
    ("replay: a row's inputs added up wrong", "stratplan/replay.py", "w[stratum.inputs.index(name)] += float(value)",
     "w[stratum.inputs.index(name)] = abs(float(value))"),
    ("flows: straight line at half speed", "stratplan/model/flows.py",
     "return x0[None, :] + (u * ts)[:, None] * g[None, :]", "return x0[None, :] + (0.5 * u * ts)[:, None] * g[None, :]"),
    ("timing: a stretched move keeps its amplitude", "stratplan/planning/timing.py",
     "out.append(replace(mv, amplitude=integral / T, duration=T, profile=profile))",
     "out.append(replace(mv, amplitude=integral, duration=T, profile=profile))"),
    ("timing: smooth peak taken as the mean", "stratplan/planning/timing.py",
     'PEAK = {"constant": 1.0, "smooth": 2.0}', 'PEAK = {"constant": 1.0, "smooth": 1.0}'),
    ("timing: smooth profile at half its frequency", "stratplan/planning/timing.py",
     "return a * (1 - np.cos(2 * math.pi * s / T))", "return a * (1 - np.cos(math.pi * s / T))"),
    ("paths: deviation to the path's sample points only", "stratplan/planning/paths.py",
     "s = np.clip(np.einsum(\"mkd,mkd->mk\", Y, AB) / self.lengths[near], 0.0, 1.0)",
     "s = np.clip(np.einsum(\"mkd,mkd->mk\", Y, AB) / self.lengths[near], 0.0, 0.0)"),
    ("paths: deviation measured in the nearest block only", "stratplan/planning/paths.py",
     "to_centre - self.radii <= bound[:, None] * (1 + 1e-12) + 1e-300", "to_centre + self.radii <= bound[:, None]"),
    ("outputs: controls.csv start times drift", "stratplan/outputs/files.py",
     "        t += mv.duration\n    return buf.getvalue()", "        t += 1.001 * mv.duration\n    return buf.getvalue()"),
    ("spec: a - b read as a + b", "stratplan/spec/expressions.py", '"-": lambda a, b: a - b', '"-": lambda a, b: a + b'),
    # a wrong model: the replay runs the same model, so only tests against the file's meaning see these
    ("spec: unary minus dropped", "stratplan/spec/expressions.py",
     "return -operand if isinstance(node.op, ast.USub) else operand", "return operand"),
    ("spec: two-argument functions read right to left", "stratplan/spec/expressions.py",
     "return self.checked(node, func(*args))", "return self.checked(node, func(*args[::-1]))"),
    ("spec: a field's mapping placed against the state reversed", "stratplan/spec/strata.py",
     "comps = tuple(parsed.get(s, sympy.Integer(0)) for s in state)",
     "comps = tuple(parsed.get(s, sympy.Integer(0)) for s in reversed(state))"),
    ("spec: a file's parameter ignored", "stratplan/spec/reader.py",
     "parameters[pname], rule = _parameter(value, pname, parameters, parameter_symbols)",
     "parameters[pname], rule = sympy.Integer(1), None"),
    ("robot: a parameter using another does not follow an override", "stratplan/model/robot.py",
     "        if k not in given:\n            try:", "        if False:\n            try:"),
    ("templates: every leg's parameters from the first leg", "stratplan/spec/templates.py",
     "                subs = self.leg_subs(leg)\n", "                subs = self.leg_subs(self.legs[0])\n"),
    ("templates: a planted leg's field read as lifted", "stratplan/spec/templates.py",
     '"stance" if leg in down else "air"', '"air" if leg in down else "stance"'),
    ("robot: a parameter override ignored", "stratplan/model/robot.py",
     "values[k] = v if isinstance(v, sympy.Basic) else _parameter(v, k)", "_parameter(v, k)"),
    ("robot: a field that moves a planted contact accepted", "stratplan/model/robot.py",
     "np.isfinite(v) and abs(v) > 1e-7]", "np.isfinite(v) and abs(v) > 1e7]"),
    ("cache: powers read back as products", "stratplan/model/cache.py", "return sympy.Pow(*parts)", "return sympy.Mul(*parts)"),
    ("refinement: a segment's end judged at ten times tol", "stratplan/planning/refinement.py",
     "if traversed and (err_end <= self.opt.tol or", "if traversed and (err_end <= 10 * self.opt.tol or"),
    ("refinement: a pass out of the tube in mid-pass is re-aimed", "stratplan/planning/passes.py",
     'self.failure.startswith("tube") and self.outside <= self.error', 'self.failure.startswith("tube")'),
    ("paths: the way to a goal not kept on uneven ground", "stratplan/planning/paths.py",
     "        if np.abs(C).max() <= tol:\n            return path", "        if True:\n            return path"),
    ("paths: the way on the ground with the derivative of the line", "stratplan/planning/paths.py",
     "            V[:, self.dep] = -_solve(", "            V[:, self.dep] = 0 * _solve("),
    ("refinement: aims that keep failing never passed over", "stratplan/planning/refinement.py",
     "        if self.aims_to_skip > 0:\n", "        if False:\n"),
    ("aiming: a stale Jacobian differenced again after any step", "stratplan/planning/aiming.py",
     "STALE_GAIN = 2.0", "STALE_GAIN = 0.0"),
    ("aiming: differences across a jump taken for a Jacobian", "stratplan/planning/aiming.py",
     "if not np.linalg.norm(change) <= miss + ROUGH * h:", "if False:"),
    ("extended: a stratum whose fields are all zero", "stratplan/planning/extended.py",
     "self.max_degree = int(self.column_degree.max(initial=0))", "self.max_degree = int(self.column_degree.max())"),
    ("selection: a rank lost anywhere taken for a singular start", "stratplan/planning/selection.py",
     "if failure is not None and failure[0] == 0.0 and ext.rank_failure(rest) is None:", "if failure is not None:"),
    ("planner: the singular start blamed however far the plan got", "stratplan/planning/planner.py",
     "if lower is None and stalled else None)", "if lower is None else None)"),
    ("compile: code shared between bodies of one length", "stratplan/model/compile.py",
     "@lru_cache(maxsize=1024)\ndef _lambdified(arguments: tuple, packed: bool, body, flat: bool, cse: bool):",
     "@lru_cache(maxsize=1024)\ndef _lambdified_memo(arguments, packed, size, flat, cse, body=None):\n"
     "    return _lambdified_uncached(arguments, packed, body, flat, cse)\n\n\n"
     "_shared = {}\n\n\ndef _lambdified(arguments, packed, body, flat, cse):\n"
     "    return _shared.setdefault((arguments, packed, len(body), flat, cse), _lambdified_uncached(arguments, packed, body, flat, cse))\n\n\n"
     "def _lambdified_uncached(arguments: tuple, packed: bool, body, flat: bool, cse: bool):"),
    ("analysis: a closure stops at a point of lower rank", "stratplan/analysis.py",
     "now == ranks and now[0] >= max(now[1], default=0)", "now == ranks"),
    ("analysis: rounding counted as a direction", "stratplan/analysis.py",
     "keep = ~zero_within_degree(norms, np.full(len(norms), degree), fields)", "keep = norms > 0"),
    ("analysis: zero beside the longest bracket of any degree", "stratplan/analysis.py",
     "vectors += _units(here, d, _scales(hf, new, lengths), field_scale)", "vectors += list(here)"),
    ("analysis: Eq. 9 from the first stratum alone", "stratplan/analysis.py",
     "    allv = [v for c in closures for v in c.vectors]\n", "    allv = list(closures[0].vectors)\n"),
    ("analysis: the strata around the point not looked at", "stratplan/analysis.py",
     "                if rank([v for c in closures for v in c.vectors], robot.n) == robot.n:\n                    break",
     "                break"),
    ("analysis: fields owned by the stratum with fewest contacts", "stratplan/analysis.py",
     "key=lambda s: (-len(s.contacts), s.index)", "key=lambda s: (len(s.contacts), s.index)"),
    ("analysis: decoupling brackets within a stratum only", "stratplan/analysis.py",
     "            if sa == sb:\n                continue", "            if sa != sb:\n                continue"),
    ("units: a leaf's amplitude times its field's length", "stratplan/planning/moves.py",
     "a if sizes is None else a / sizes[b.generator]", "a if sizes is None else a * sizes[b.generator]"),
    ("units: the root taken without the leaves' lengths", "stratplan/planning/moves.py",
     "r = (abs(c) * leaf_size(algebra, index, sizes)) ** (1.0 / d)", "r = abs(c) ** (1.0 / d)"),
    ("units: fictitious inputs left in unit-length units", "stratplan/planning/extended.py",
     "return (V if scale is None else V * scale), None", "return V, None"),
    ("units: the check's brackets judged by the longest field alone", "stratplan/analysis.py",
     "lengths = typical if typical.max() > 0 else None", "lengths = None"),
    ("units: a column's unit from the longest generator", "stratplan/planning/extended.py",
     "units = self.column_lengths(self._typical_sizes())",
     "units = self.column_lengths([np.full(len(t), t.max()) for t in self._typical_sizes()])"),
    ("units: relations solved on the raw columns", "stratplan/planning/relations.py",
     "r = np.linalg.lstsq(P, F[:, j] / unit[j], rcond=None)[0]",
     "r = np.linalg.lstsq(F[:, pivots], F[:, j], rcond=None)[0] * unit[pivots] / unit[j]"),
    ("units: the pass's columns judged by the longest field", "stratplan/planning/extended.py",
     "self.column_units()[use]), compute_uv=False), n)", "None), compute_uv=False), n)"),
    ("deadline: never checked inside a flow", "stratplan/replay.py",
     "if past_deadline():  # every call", "if False:  # every call"),
    ("spec: no pure-Python reading of what libyaml refuses", "stratplan/spec/yaml_nodes.py",
     "if loader_class is LOADERS[-1]:  # the last loader's error is the one reported", "if True:"),
    ("spec: Python's SyntaxWarning let through", "stratplan/spec/expressions.py",
     'warnings.simplefilter("error", SyntaxWarning)', 'warnings.simplefilter("ignore", SyntaxWarning)'),
    ("spec: a split at a comma inside a call not named", "stratplan/spec/validate.py",
     'return any(isinstance(v, str) and v.count("(") != v.count(")") for v in values)', "return False"),
    ("spec: abs not the same function as Abs", "stratplan/spec/expressions.py",
     'FUNCTIONS.update({"abs": FUNCTIONS["Abs"],', 'FUNCTIONS.update({"abs": FUNCTIONS["sign"],'),
    ("brackets: no size test before a bracket", "stratplan/lie/brackets.py",
     "            if size > MAX_BRACKET_NODES:", "            if False:"),
    ("brackets: a bracket never interrupted at the deadline", "stratplan/lie/brackets.py",
     "                with _interrupted_at(_DEADLINE.get()):", "                with contextlib.nullcontext():"),
    ("brackets: the preparation's deadline never read", "stratplan/lie/brackets.py",
     "            if time.perf_counter() > _DEADLINE.get():", "            if False:"),
    ("planner: the preparation given the time limit alone", "stratplan/planning/planner.py",
     "preparation = t + max(problem.time_limit, PREPARATION_FLOOR)", "preparation = t + problem.time_limit"),
    ("refinement: an outgrown pass replayed", "stratplan/planning/refinement.py",
     "reference=first.step)", "reference=None)"),
    ("selection: every order searched with the switching of the first", "stratplan/planning/selection.py",
     "return switching(k) if callable(switching) else switching", "return switching(2) if callable(switching) else switching"),
    ("coordinates: a piece started from 0", "stratplan/planning/coordinates.py",
     "H = H0[b_][None, :] + cumulative_integral(R)", "H = cumulative_integral(R)"),
    ("coordinates: a piece's rates not scaled by its length", "stratplan/planning/coordinates.py",
     "R = (b - a) * R", "R = R"),
    ("replay: NaN rates integrated until the budget", "stratplan/replay.py",
     "if calls[0] == 1 or undefined[0] >= UNDEFINED_RUN:", "if False:"),
    ("aiming: a probe with no pass differenced", "stratplan/planning/aiming.py",
     'if moved.failure is not None and moved.failure.startswith("planning"):', "if False:"),
    ("moves: a crossing word never squeezed", "stratplan/planning/moves.py",
     "    if not used > CLOSE or m == 0 or m == d or not np.isfinite(used):", "    if True:"),
    ("moves: the widened leaves not grown (the leading term changed)", "stratplan/planning/moves.py",
     "a / k if flag else a * wide)", "a / k if flag else a)"),
    ("moves: the widening not capped", "stratplan/planning/moves.py",
     "k = min(used / SQUEEZE_TO, SQUEEZE_MAX, WIDEN_MAX ** ((d - m) / m))", "k = min(used / SQUEEZE_TO, SQUEEZE_MAX)"),
    ("endings: a time limit at a bound not named", "stratplan/planning/endings.py",
     'if recent and recent[-1].startswith(("limit", "tube")):', "if False:"),
    ("coordinates: DOP853 on a piece without its budget", "stratplan/planning/coordinates.py",
     "lo, hi, H0, PIECE_EVALUATIONS))", "lo, hi, H0))"),
    ("lie: the deadline's alarm fires once", "stratplan/lie/brackets.py",
     "max(left, 1e-3), ALARM_REPEAT)", "max(left, 1e-3))"),
    ("flows: Chebyshev tails accepted at 1e-9", "stratplan/chebyshev.py",
     "RESOLUTION_TOL = 1e-13", "RESOLUTION_TOL = 1e-9"),
]


def tracked_files():
    out = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=True).stdout
    return [line for line in out.splitlines() if line]


def run_tests(copy: Path, timeout):
    """Exit code (None on timeout) and last line of the tests run in the copy."""
    env = dict(os.environ, PYTHONPATH=str(copy), CI="true", STRATPLAN_CACHE="off")
    try:
        p = subprocess.run([sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", *TESTS], cwd=copy,
                           env=env, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return None, f"timed out after {timeout} s"
    return p.returncode, (p.stdout.strip().splitlines() or ["?"])[-1]


def run_mutant(copy: Path, name, path, old, new, timeout=240):
    target = copy / path
    original = target.read_text()
    assert original.count(old) == 1, f"{name}: the text to replace is not found exactly once in {path}"
    target.write_text(original.replace(old, new))
    started = time.perf_counter()
    try:
        code, how = run_tests(copy, timeout)
    finally:
        target.write_text(original)
    # pytest exits 1 on failing tests (2 when -x stops the parallel workers at the first); otherwise 2-5
    # (interrupted, internal error, usage, nothing collected) are not a kill but a broken campaign
    if code == 2 and " failed" in how:
        code = 1
    if code not in (None, 0, 1):
        raise SystemExit(f"{name}: pytest exited {code} ({how}); is every file in TESTS tracked by git?")
    return code != 0, how, time.perf_counter() - started


def main(words):
    chosen = [m for m in MUTANTS if not words or any(w in m[0] for w in words)]
    with tempfile.TemporaryDirectory() as folder:
        copy = Path(folder) / "repo"
        for rel in tracked_files():
            dest = copy / rel
            dest.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(ROOT / rel, dest)
        # stratplan.cli is cli/ (pyproject's package-dir): without this link the editable install's
        # finder gave the tests the working tree's cli/, and a mutant of the command line always survived
        (copy / "stratplan" / "cli").symlink_to(Path("..") / "cli")
        started = time.perf_counter()
        code, how = run_tests(copy, 3600)
        if code != 0:
            raise SystemExit(f"the tests fail without a mutant ({how}): fix them first")
        # a mutant that runs twice as long as the clean tests is killed (a plan that no longer converges
        # runs into its time limit); relative, so that a slow machine does not count survivors as kills
        timeout = max(240.0, 2.0 * (time.perf_counter() - started))
        print(f"clean run {time.perf_counter() - started:.0f} s; a mutant is killed past {timeout:.0f} s", flush=True)
        results = []
        for name, path, old, new in chosen:
            killed, how, seconds = run_mutant(copy, name, path, old, new, timeout)
            results.append((name, killed, how, seconds))
            print(f"{'killed  ' if killed else 'SURVIVED'} {seconds:6.0f} s  {name}: {how}", flush=True)
    areas = {}
    for name, killed, _, _ in results:
        area = name.split(":")[0]
        done = areas.setdefault(area, [0, 0])
        done[0] += killed
        done[1] += 1
    print("\n| area | killed | mutants |\n|---|---:|---:|")
    for area, (k, n) in areas.items():
        print(f"| {area} | {k} | {n} |")
    total = sum(k for _, k, _, _ in results)
    print(f"| all | {total} | {len(results)} ({100 * total / max(1, len(results)):.0f} % killed) |")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
