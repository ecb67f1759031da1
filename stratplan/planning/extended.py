"""The stratified extended system (paper Eqs. 3, 4 and 10) and its fictitious inputs.

On each stratum the P. Hall basis up to the stratum's order gives the extended fields; the stratified
extended system is their union over the bottom stratum and the higher strata around it. Fields that
vanish identically are left out, and a field equal to one already taken (from a stratum with at least
as many contacts, ERRATA Section 5) is merged into it. Fictitious inputs solve Eq. 4 along gamma(t):
the square system or the minimum-norm solution.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import sympy

from ..analysis import LARGEST_VALUE, NOT_COMPUTABLE, ZERO_FRACTION, computable, normalized_columns, zero_within_degree
from ..lie.brackets import HallFields, _sample_points
from ..errors import PlanningError
from ..model.compile import compile_vector
from .moves import leaf_size
from .relations import _first_equal, _trivial, field_relations

__all__ = ["Block", "stratum_block", "merged_block", "ExtendedColumn", "ExtendedSystem", "block_hall_fields",
           "RANK_RTOL"]

RANK_RTOL = 1e-8
#: a generator's length where a pass starts counts as at least this fraction of its typical length
VANISHING = 0.1


@dataclass(frozen=True)
class Block:
    """Generators of one free nilpotent Lie algebra: fields given as (stratum, input) pairs.

    The paper's block structure has one block per stratum; exact steering of coupled strata uses one
    block whose generators are the merged fields of all strata (moves then alternate strata)."""

    name: str
    generators: tuple  # ((stratum name, input name), ...)
    order: int

    def labels(self, single_stratum: bool):
        return tuple(i if single_stratum else f"{s}.{i}" for s, i in self.generators)


def stratum_block(stratum, order: int) -> Block:
    return Block(stratum.name, tuple((stratum.name, i) for i in stratum.inputs), order)


def merged_block(robot, strata, order: int) -> Block:
    """One block over the fields of all these strata, each equal field once (owned by the stratum
    with the most contacts, as :func:`stratplan.analysis.field_owners` merges them)."""
    from ..analysis import field_owners

    owners = field_owners(robot, strata)
    gens = tuple((s.name, i) for s in strata for i in s.inputs if owners[(s.name, i)] == (s.name, i))
    return Block("merged", gens, order)


def block_hall_fields(robot, block: Block) -> HallFields:
    """The block's P. Hall fields up to its order, computed once per robot and reused across orders."""
    cache = robot.__dict__.setdefault("_hall_cache", {})
    key = block.generators
    have = cache.get(key)
    if have is None or have.k < block.order:
        fields = [robot.stratum(s).fields[robot.stratum(s).inputs.index(i)] for s, i in block.generators]
        single = len({s for s, _ in block.generators}) == 1
        have = HallFields(fields, robot.x, block.order, block.labels(single), reuse=have, memo=robot.cache,
                         memo_key=block.generators)
        cache[key] = have
    return have if have.k == block.order else have.truncated(block.order)


@dataclass(frozen=True)
class ExtendedColumn:
    block: int  # index into ExtendedSystem.blocks
    element: int  # index of the Hall element in that block's basis
    label: str  # e.g. "S12:[u1,u2]"


def _rank_lost(S, n):
    """Per row of singular values S (descending) of the fields' unit columns: do the fields fail to
    span R^n there (Eq. 4 has no solution, or only an ill-conditioned one)? Judged on unit columns,
    the test does not depend on how the fields are scaled."""
    return S[:, n - 1] < RANK_RTOL * np.maximum(S[:, 0], 1e-300)


class ExtendedSystem:
    """Extended fields of a list of blocks (strata, or merged strata), compiled for numeric use."""

    def __init__(self, robot, blocks):
        self.robot = robot
        self.blocks = list(blocks)
        self.orders = {b.name: b.order for b in self.blocks}
        self.hall = [block_hall_fields(robot, b) for b in self.blocks]
        candidates = []
        for b, hf in enumerate(self.hall):
            for i in range(len(hf.basis)):
                if not hf.zero[i]:
                    candidates.append((b, i, hf.fields[i]))
        # merge equal fields (the first of each kind is kept)
        fields = [c[2] for c in candidates]
        key = tuple((b.generators, b.order) for b in self.blocks)
        first = robot.cache.get("equal_fields", key, lambda: _first_equal(fields, robot))
        columns, kept, column_of = [], [], {}
        self.merged = {}  # (block, element) -> column label it was merged into
        for j, (b, i, _) in enumerate(candidates):
            if first[j] != j:
                b0, i0, _ = candidates[first[j]]
                self.merged[(b, i)] = f"{self.blocks[b0].name}:{self.hall[b0].label(i0)}"
                column_of[(b, i)] = column_of[(b0, i0)]
                continue
            column_of[(b, i)] = len(columns)
            columns.append(ExtendedColumn(b, i, f"{self.blocks[b].name}:{self.hall[b].label(i)}"))
            kept.append(j)
        self.columns = columns
        # per block, the column of each generator's field (-1: a zero field, which has none)
        self._generator_columns = [[next((column_of.get((b, i), -1) for i, e in enumerate(hf.basis)
                                          if e.is_generator and e.generator == g), -1)
                                    for g in range(len(blk.generators))]
                                   for b, (blk, hf) in enumerate(zip(self.blocks, self.hall))]
        self.column_degree = np.array([self.hall[c.block].basis[c.element].degree for c in columns])
        # strata whose fields are all zero (feet planted, nothing moves) have no column: rank 0
        self.max_degree = int(self.column_degree.max(initial=0))
        self._matrix = compile_vector(sympy.Matrix.hstack(sympy.zeros(robot.n, 0), *[candidates[j][2] for j in kept]),
                                      robot.x)
        self.block_dims = [len(hf.basis) for hf in self.hall]
        self.reductions = []
        for b, hf in zip(self.blocks, self.hall):
            r = robot.cache.get("relations", (b.generators, b.order), lambda hf=hf: field_relations(hf, robot.n))
            self.reductions.append(None if _trivial(r, hf) else r)  # no relation: nothing to reduce

    @property
    def algebras(self):
        return [hf.algebra for hf in self.hall]

    def matrix(self, x) -> np.ndarray:
        """n x p matrix of the extended fields at x (Eq. 10); NaN or inf where a field is undefined
        (callers test it; numpy's warning would reach the user's terminal)."""
        with np.errstate(all="ignore"):
            return self._matrix(x)

    def generator_sizes(self, x) -> list:
        """Per block, the lengths of its generators' fields at x, for the moves' amplitudes
        (:func:`.moves.word_for`) and the thresholds of what is worth realising; None for a block
        whose fields are all zero or undefined. A length is at least :data:`VANISHING` times the field's typical length (over the
        random sample points) or the block's longest length at x, whichever is less: a field that
        vanishes near x (``tan(theta)`` at theta = 0) is not taken for one in tiny units, whose moves
        would be huge; a field in other units is k times longer everywhere, so the floor leaves it
        alone. One zero or undefined both ways gets the others' geometric mean. The last answer is
        kept, shared (read-only): an aim correction plans every probe from the same x."""
        x = np.asarray(x, dtype=float)
        memo = self.__dict__.get("_sizes_memo")
        if memo is not None and memo[0] == x.tobytes():
            return memo[1]
        E = self.matrix(x)
        out = []
        for cols, typical in zip(self._generator_columns, self._typical_sizes()):
            s = np.array([np.sqrt(E[:, c] @ E[:, c]) if c >= 0 else 0.0 for c in cols])
            s[~np.isfinite(s)] = 0.0
            # never above the longest here: exp(400 x) is 1e225 somewhere, and a length taken from
            # there made every flow of the pass that long
            floor = VANISHING * np.minimum(typical, s.max())
            s = np.maximum(s, floor)
            ok = s > 0
            if not ok.any():
                out.append(None)
                continue
            s[~ok] = np.exp(np.mean(np.log(s[ok])))
            s.flags.writeable = False
            out.append(s)
        self._sizes_memo = (x.tobytes(), out)
        return out

    def _typical_sizes(self) -> list:
        """Per block, the root mean square length of each generator's field over the sample points
        of the zero tests where it is finite (0 where it is nowhere)."""
        if "_typical" not in self.__dict__:
            n = self.robot.n
            E = self._matrix.many(np.asarray(_sample_points(n), dtype=float))
            typical = []
            with np.errstate(all="ignore"):  # a field may overflow at a sample point: inf, then left out
                L = np.sqrt(np.einsum("kij,kij->kj", E, E))  # (points, columns)
                L = np.where(np.isfinite(L), L, np.nan)
                for cols in self._generator_columns:
                    typical.append(np.array([np.sqrt(np.nanmean(L[:, c] ** 2))
                                             if c >= 0 and np.isfinite(L[:, c]).any() else 0.0 for c in cols]))
            self._typical = typical
        return self._typical

    def column_units(self) -> np.ndarray:
        """Per column, the product over its leaves of its generators' typical lengths (over the
        sample points; 0 where a field is nowhere finite): the column's size in the inputs' units.
        A bracket of degree d scales as the d-th power of the fields, so a zero test against these
        does not depend on the units. Typical, not local, lengths: units are global, and a field
        that vanishes or blows up near a point (a pole of tan) is geometry, not units."""
        if "_units" not in self.__dict__:
            with np.errstate(all="ignore"):
                units = self.column_lengths(self._typical_sizes())
            self._units = np.where(np.isfinite(units), units, 0.0)
        return self._units

    def basis_lengths(self, sizes) -> list:
        """Per block, per Hall element, the length in the state of a unit fictitious input or P. Hall
        coordinate: the product of its generators' sizes over its leaves (1 where ``sizes`` is None).
        Tests of accuracy judge inputs and coordinates in these units, not in the inputs' own."""
        memo = self.__dict__.get("_lengths_memo")
        if memo is None or memo[0] is not sizes:  # kept for the sizes :meth:`generator_sizes` keeps
            sizes_or_none = [None] * len(self.hall) if sizes is None else sizes
            self._lengths_memo = memo = (sizes, [np.array([leaf_size(hf.algebra, i, s) for i in range(len(hf.basis))])
                                                 for hf, s in zip(self.hall, sizes_or_none)])
        return memo[1]

    def column_lengths(self, sizes) -> np.ndarray:
        """:meth:`basis_lengths` of the columns of E."""
        lengths = self.basis_lengths(sizes)
        return np.array([lengths[c.block][c.element] for c in self.columns])

    def column_scales(self, sizes) -> np.ndarray | None:
        """Per column, 1 / (the product of its generators' sizes over its leaves): the columns of E
        times these are the extended fields of generators of unit length (None: no block has sizes)."""
        if all(s is None for s in sizes):
            return None
        return 1.0 / self.column_lengths(sizes)

    def fictitious_inputs(self, x, xdot, t=None, degree: int | None = None, scale=None):
        """Minimum-norm v with E(x) v = xdot (Eq. 4) over the fields of degree <= ``degree`` (default
        all); the others get v = 0. PlanningError where those fields lose rank. ``scale``
        (:meth:`column_scales`): the norm is taken in the units where every generator has unit
        length, so the solution does not depend on the units of the inputs."""
        V, bad = self.fictitious_inputs_many(np.asarray(x, float)[None, :], np.asarray(xdot, float)[None, :], degree,
                                             scale)
        if bad is not None:
            raise PlanningError(self.rank_message(x, t))
        return V[0]

    def fictitious_inputs_many(self, X, Xdot, degree: int | None = None, scale=None):
        """:meth:`fictitious_inputs` at many points at once (rows of X and Xdot): one batched inverse
        for square systems that are well conditioned, else one batched SVD.

        Returns (V, bad): V has a row per point, ``bad`` the index of the first point where the
        fields lose rank (or are not finite), else None."""
        n = self.robot.n
        E = self._matrix.many(X)
        use = self._columns_up_to(degree)
        if use is not None:
            E = E[:, :, use]
        # the solve in the units of unit-length generators (v is scaled back below); the tests of
        # size and rank on the fields themselves, as rank_message reports them
        Es = E if scale is None else E * (scale if use is None else scale[use])
        V = np.zeros((X.shape[0], len(self.columns)))
        with np.errstate(all="ignore"):
            if not np.abs(E).max(initial=0.0) < LARGEST_VALUE:
                return V, int(np.argmin(computable(E, axis=(1, 2))))
            if E.shape[2] < n:
                return V, 0
            vs = self._square_solve(Es, Xdot) if E.shape[2] == n else None
            if vs is None:  # the minimum-norm solution by SVD; the rank test on unit columns
                units = self.column_units() if use is None else self.column_units()[use]
                low = _rank_lost(np.linalg.svd(normalized_columns(E, units), compute_uv=False), n)
                if low.any():
                    return V, int(np.argmax(low))
                U, S, Wt = np.linalg.svd(Es, full_matrices=False)
                coef = np.einsum("kij,ki->kj", U[:, :, :n], Xdot) / S[:, :n]
                vs = np.einsum("kjl,kj->kl", Wt[:, :n, :], coef)
                degrees = self.column_degree if use is None else self.column_degree[use]
                vs = graded_inputs(Es, Xdot, degrees, vs, S[:, 0])
        if use is None:
            V = vs
        else:
            V[:, use] = vs
        return (V if scale is None else V * scale), None

    @staticmethod
    def _square_solve(E, Xdot):
        """v = E^-1 xdot for square E when every E is surely well conditioned, else None (then the
        SVD decides). With Frobenius norms, 1/|E^-1|_F <= s_min and |E|_F >= s_max, so passing this
        test implies the rank test s_min >= RANK_RTOL max(1, s_max)."""
        try:
            Einv = np.linalg.inv(E)
        except np.linalg.LinAlgError:
            return None
        big = np.sqrt(np.einsum("kij,kij->k", Einv, Einv))
        scale = np.maximum(1.0, np.sqrt(np.einsum("kij,kij->k", E, E)))
        if not np.all(big * scale * RANK_RTOL <= 1.0):
            return None
        return np.einsum("kij,kj->ki", Einv, Xdot)

    def _columns_up_to(self, degree):
        """Indices of the columns of degree <= ``degree`` (None: all of them)."""
        memo = self.__dict__.setdefault("_columns_memo", {})
        if degree not in memo:
            idx = np.flatnonzero(self.column_degree <= degree) if degree is not None else None
            memo[degree] = None if idx is None or len(idx) == len(self.columns) else idx
        return memo[degree]

    def spanning_degree(self, path):
        """The smallest degree d whose fields (degree <= d) span along the path, or None.

        Fictitious inputs go on these fields only (Lafferriere-Sussmann): the coordinates of deeper
        Hall elements are still integrated from h' = A(h) v and realised by the moves, which is what a
        higher order adds; putting inputs on deep brackets that repeat spanned directions only makes
        the moves larger."""
        for d in range(1, self.max_degree + 1):
            if self.rank_failure(path, degree=d) is None:
                return d
        return None

    def rank_failure(self, path, samples: int = 21, degree: int | None = None):
        """First (t, x) in a grid on [0, 1] where the fields (of degree <= ``degree``) do not span
        at path(t), or None."""
        if degree is not None and degree >= self.max_degree:
            degree = None  # every field
        memo = self.__dict__.setdefault("_rank_memo", {})
        key = (id(path), samples, degree)
        if key in memo and memo[key][0] is path:
            return memo[key][1]
        if len(memo) > 64:
            memo.clear()
        use = slice(None) if degree is None else self.column_degree <= degree
        ts = np.linspace(0.0, 1.0, samples)
        X = path.points(ts)
        n = self.robot.n
        if (len(self.columns) if degree is None else int(np.count_nonzero(use))) < n:  # too few fields
            memo[key] = (path, (0.0, X[0]))
            return memo[key][1]
        with np.errstate(all="ignore"):
            E = self._matrix.many(X)[:, :, use]
            bad = ~computable(E, axis=(1, 2))
            bad |= _rank_lost(np.linalg.svd(normalized_columns(np.where(bad[:, None, None], 0.0, E),
                                                               self.column_units()[use]), compute_uv=False), n)
        failure = None
        if bad.any():
            k = int(np.argmax(bad))
            failure = float(ts[k]), X[k]
        memo[key] = (path, failure)
        return failure

    def rank_message(self, x, t=None, hint: bool = True) -> str:
        from ..analysis import complement, describe_direction, rank, rank_margin

        E = self.matrix(x)
        where = f" at t={t:.4g}" if t is not None else ""
        state = ", ".join(f"{k}={v:.4g}" for k, v in zip(self.robot.state, x))
        if not computable(E):
            return (f"the extended system is not defined{where} (state {state}): a field or bracket is "
                    f"{NOT_COMPUTABLE}" + ("; choose another path" if hint else ""))
        lost = self.scale_loss(E)
        if lost:
            return f"the extended system loses rank numerically{where} (state {state}): {lost}"
        missing = "; ".join(describe_direction(v, self.robot.state) for v in complement(E.T, self.robot.n))
        if not missing:  # spanning, but too ill-conditioned for Eq. 4 to be solved accurately
            text = (f"the extended system is nearly singular{where} (state {state}): the smallest singular value "
                    f"of its unit directions is {rank_margin(E.T, self.robot.n):.2g} of the largest, below the "
                    f"{RANK_RTOL:g} the planner needs to solve for fictitious inputs")
            return text + (". Choose another path or a higher --order" if hint else "")
        text = (f"the extended system loses rank{where} (rank {rank(E.T, self.robot.n)} of {self.robot.n}, "
                f"state {state}); missing directions: {missing}")
        return text + (". Choose another path or a higher --order" if hint else "")

    def scale_loss(self, E) -> str | None:
        """Why the rank of E (n x p at one point) is lost to scale rather than direction, or None: some
        columns are too short beside the longest (:meth:`drowned_columns`), or some coordinates move
        too slowly beside another (the state's units: :meth:`lost_to_units`)."""
        kind = self.scale_loss_kind(E)
        if kind == "fields":
            drowned, norms = self.drowned_columns(E), np.linalg.norm(E, axis=0)
            return (f"its fields differ in size by a factor of {norms.max() / norms[drowned].min():.1g} there (near a "
                    f"pole of a field, or parameters of very different sizes), so "
                    f"{', '.join(self.columns[j].label for j in drowned[:4])} count as zero beside "
                    f"{self.columns[int(np.argmax(norms))].label}; choose a goal or path farther from the pole, or "
                    "rescale the parameters")
        if kind is None:
            return None
        rows = np.abs(E).max(axis=1)
        slow = [k for k, r in zip(self.robot.state, rows) if r <= RANK_RTOL * rows.max()] or ["another coordinate"]
        fast = self.robot.state[int(np.argmax(rows))]
        return (f"its fields and brackets move {fast} {rows.max() / rows[rows > 0].min():.1g} times as fast as "
                f"{', '.join(slow[:4])}, so those directions count as zero beside {fast} (a rank lost to the "
                "state's units); state the coordinates in units of similar size, or rescale the parameters")

    def scale_loss_kind(self, E) -> str | None:
        """Which scale loses the rank of E (:meth:`scale_loss`): "fields" (:meth:`drowned_columns`,
        asked first), "units" (:meth:`lost_to_units`) or None."""
        if self.drowned_columns(E):
            return "fields"
        return "units" if self.lost_to_units(E) else None

    def lost_to_units(self, E) -> bool:
        """Whether E (n x p at one point) spans once each of its rows is scaled to 1 but not as it is:
        some coordinates move too slowly beside another (l = 1e30 in the hexapod) for float64."""
        from ..analysis import rank

        if not E.size:  # no field at all: no scale to lose
            return False
        rows = np.abs(E).max(axis=1)
        return rank(E.T, self.robot.n) < rank((E / np.where(rows > 0, rows, 1.0)[:, None]).T, self.robot.n)

    def drowned_columns(self, E) -> list:
        """Columns of E (n x p at one point) that the rank test calls zero beside the longest column,
        though they are not zero beside the columns of their own degree and the fields: a rank lost to
        scale, not to direction (a car steered near pi/2: a unit field beside brackets of 1e25)."""
        norms = np.linalg.norm(E, axis=0)
        drowned = ~zero_within_degree(norms, self.column_degree) & (norms <= ZERO_FRACTION * norms.max(initial=0.0))
        return [int(j) for j in np.flatnonzero(drowned)]

    def split_many(self, V):
        """:meth:`split` for rows of V: per stratum, an array (rows, Hall basis)."""
        out = [np.zeros((V.shape[0], d)) for d in self.block_dims]
        for j, c in enumerate(self.columns):
            out[c.block][:, c.element] = V[:, j]
        return out

    def split(self, v):
        """Fictitious inputs per stratum, as vectors over each stratum's Hall basis."""
        return [rows[0] for rows in self.split_many(np.asarray(v, float)[None, :])]





def graded_inputs(E, Xdot, degrees, minimum_norm, largest):
    """The fictitious inputs on the fields of the lowest degree whose span holds xdot at every row
    (E per row, in the units of unit-length generators; ``largest``: E's largest singular value per
    row), the minimum norm on those and 0 on the deeper ones; ``minimum_norm`` (over every field)
    where only the deepest degree holds it. A degree-d input costs moves of about |v|^(1/d), and
    the minimum norm spreads xdot over every field with a component along it: it drove the
    two-trailer car straight forward a third of the way by the drive and the rest by two brackets of
    degree 5 (Lafferriere and Sussmann leave the choice of v open). One degree for all the rows (a
    path's nodes), so that v stays smooth along the path; where the two agree to round-off, the
    minimum norm's bits. The spans are nested, so the degrees are tried from the deepest but one
    down, and most calls (xdot needs every degree) cost one solve."""
    levels = sorted(set(int(d) for d in degrees))
    size = 1e-10 * (1.0 + np.abs(Xdot).max(axis=1))
    floor = RANK_RTOL * np.maximum(1.0, largest)[:, None]
    found = minimum_norm
    for level in reversed(levels[:-1]):
        use = degrees <= level
        U, S, Wt = np.linalg.svd(E[:, :, use], full_matrices=False)
        inverse = np.divide(1.0, S, out=np.zeros_like(S), where=S > floor)
        V = np.zeros_like(minimum_norm)
        V[:, use] = np.einsum("kji,kj,klj,kl->ki", Wt, inverse, U, Xdot)
        residual = np.abs(np.einsum("kij,kj->ki", E, V) - Xdot).max(axis=1)
        if not np.all(residual <= size):  # NaN fails too
            break
        found = V
    if np.all(np.abs(found - minimum_norm) <= 1e-12 * (1.0 + np.abs(minimum_norm).max(axis=1))[:, None]):
        return minimum_norm  # the same inputs (deeper fields orthogonal to xdot): the same bits
    return found
