"""Robots described by legs instead of by strata: a template of per-leg coordinates, contact, and
stance/air fields, with a rule for which sets of legs may be down (issue 4).

The template is expanded lazily: :class:`LegTemplate` builds the :class:`~stratplan.spec.StratumSpec`
of one allowed contact set when asked, so strata a plan never visits cost nothing. Leg ``L``'s
coordinate ``phi`` becomes the state ``phi_L``, its parameter ``side`` the parameter ``side_L``, its
input ``swing`` the input ``swing_L``; its contact is named ``L``. The stratum where the legs in D are
down is called ``down_all`` (every leg) or ``up_<lifted legs>``.
"""
from __future__ import annotations

import itertools
from dataclasses import dataclass
from math import comb

import sympy

__all__ = ["LegTemplate", "stratum_name"]


def stratum_name(legs, down) -> str:
    lifted = [g for g in legs if g not in down]
    return "down_all" if not lifted else "up_" + "_".join(lifted)


@dataclass
class LegTemplate:
    legs: tuple  # leg names, in order
    coordinates: tuple  # per-leg coordinate base names
    leg_parameters: dict  # base name -> tuple of per-leg sympy numbers
    inputs: dict  # kind -> {"stance": {target: expr}|None, "air": ...}; target: body state or coordinate
    template_symbols: dict  # base name -> Symbol, for coordinates and leg parameters
    state: tuple  # the full state (body + per-leg), as in the expanded file
    state_symbols: tuple
    parameter_symbols: dict  # full parameter names -> Symbol
    min_down: int | None
    allowed_sets: tuple | None  # explicit frozensets of legs down
    order: int
    mark: tuple

    # ---- per-leg substitution ------------------------------------------------------------------
    def leg_subs(self, leg) -> dict:
        out = {}
        for base, sym in self.template_symbols.items():
            full = f"{base}_{leg}"
            if base in self.coordinates:
                out[sym] = self.state_symbols[self.state.index(full)]
            else:
                out[sym] = self.parameter_symbols[full]
        return out

    def contact_expression(self, expr, leg):
        return expr.subs(self.leg_subs(leg), simultaneous=True)

    # ---- the rule --------------------------------------------------------------------------------
    def allowed(self, down) -> bool:
        down = frozenset(down)
        if not down <= set(self.legs):
            return False
        if self.allowed_sets is not None:
            return down in self.allowed_sets
        return len(down) >= self.min_down

    def count(self) -> int:
        if self.allowed_sets is not None:
            return len(self.allowed_sets)
        n = len(self.legs)
        return sum(comb(n, k) for k in range(self.min_down, n + 1))

    def sort_key(self, down) -> tuple:
        """Canonical order: more legs down first, then by the lifted legs in leg order."""
        lifted = tuple(i for i, g in enumerate(self.legs) if g not in down)
        return (len(lifted), lifted)

    def subsets(self, within, max_lifted=None):
        """Allowed sets of legs down inside ``within``, lazily, most legs down first."""
        within = [g for g in self.legs if g in within]
        top = len(within) if max_lifted is None else min(max_lifted, len(within))
        for r in range(top + 1):
            for lifted in itertools.combinations(within, r):
                down = frozenset(within) - set(lifted)
                if self.allowed(down):
                    yield down

    def all_sets(self):
        return self.subsets(self.legs)

    def lowest_containing(self, touching):
        """The allowed set with the most legs down that contains ``touching``, or None."""
        rest = [g for g in self.legs if g not in touching]
        for r in range(len(rest) + 1):
            for lifted in itertools.combinations(rest, r):
                down = frozenset(self.legs) - set(lifted)
                if self.allowed(down):
                    return down
        return None

    # ---- strata --------------------------------------------------------------------------------
    def stratum_fields(self, down) -> dict:
        """input name -> field (tuple over the full state) on the stratum with ``down`` legs down."""
        fields = {}
        for leg in self.legs:
            for kind, forms in self.inputs.items():
                comps = self._leg_field(leg, kind, "stance" if leg in down else "air")
                if comps is not None:
                    fields[f"{kind}_{leg}"] = comps
        return fields

    def _leg_field(self, leg, kind, form_name):
        """The field of input ``kind`` of ``leg`` in stance or air (each built once)."""
        memo = self.__dict__.setdefault("_leg_fields", {})
        key = (leg, kind, form_name)
        if key not in memo:
            form = self.inputs[kind][form_name]
            if form is None:
                memo[key] = None
            else:
                subs = self.leg_subs(leg)
                comps = [sympy.Integer(0)] * len(self.state)
                for target, e in form.items():
                    name = f"{target}_{leg}" if target in self.coordinates else target
                    comps[self.state.index(name)] = e.subs(subs, simultaneous=True)
                memo[key] = tuple(comps)
        return memo[key]
