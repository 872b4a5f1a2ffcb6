"""Load combinations: partial factors and combination factors (EN 1990), and the set of cases they use.

A combination is a linear sum of load cases, sum_i gamma_i F_i, for one limit state: 'uls'
(ultimate: stresses, buckling) or 'sls' (serviceability: deflection). :func:`en1990` builds
the usual set from the cases' actions (EN 1990, 6.4.3.2 expression (6.10) and 6.5.3 (6.14b),
with the recommended values of Annex A1, Table A1.1 and A1.2(B)):

* ULS, permanent alone: gamma_G G;
* ULS, each variable case leading: gamma_G G + gamma_Q Q_1 + sum_j gamma_Q psi_0,j Q_j, one
  accompanying case per other action (every choice of them), and for a leading wind also
  gamma_G,inf G + gamma_Q W (the permanent load favourable: uplift);
* SLS characteristic: G, and G + Q_1 + sum_j psi_0,j Q_j for each leading case.

Defaults: gamma_G = 1.35, gamma_G,inf = 1.0, gamma_Q = 1.5; psi_0 = 0 for imposed loads on
roofs (category H), 0.5 for snow (sites up to 1000 m), 0.6 for wind. Imposed loads on roofs are
not combined with snow or wind (EN 1991-1-1, 3.3.2(1)). Cases of one action are alternatives
(two wind directions never act together).
"""

from __future__ import annotations

import itertools
import re
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from .loading import ACTIONS, DURATIONS, FaceLoads, LoadCase

__all__ = [
    "LIMIT_STATES",
    "PSI0",
    "Combination",
    "LoadSet",
    "en1990",
    "parse_combination",
    "COMBINATION_HELP",
]

LIMIT_STATES = ("uls", "sls")
#: EN 1990 Table A1.1, recommended psi_0 (imposed: category H, roofs; snow: sites <= 1000 m).
PSI0 = {"imposed": 0.0, "snow": 0.5, "wind": 0.6}
COMBINATION_HELP = ("'en1990' (the EN 1990 set from the cases' actions) or 'LIMIT:NAME=F*CASE+F*CASE' "
                    "with LIMIT uls or sls, e.g. 'uls:snow=1.35*dead+1.5*snow'")


@dataclass(frozen=True)
class Combination:
    """A factored sum of load cases for one limit state.

    Attributes
    ----------
    name : str
    limit_state : {'uls', 'sls'}
    factors : tuple of (case name, factor)
    rule : str
        Where the factors come from ('EN 1990 (6.10)', 'given', ...).
    """

    name: str
    limit_state: str
    factors: tuple
    rule: str = "given"

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name.strip():
            raise InputError(f"combination name {self.name!r} is not allowed; give a non-empty name")
        if self.limit_state not in LIMIT_STATES:
            raise InputError(f"combination {self.name!r}: limit_state {self.limit_state!r} is not allowed; "
                             f"use {' or '.join(LIMIT_STATES)}")
        rows = []
        for item in self.factors:
            try:
                case, f = item
                f = float(f)
            except (TypeError, ValueError):
                raise InputError(f"combination {self.name!r}: factor {item!r} must be (case, number)") from None
            if not np.isfinite(f) or f < 0:
                raise InputError(f"combination {self.name!r}: the factor of {case!r} must be a finite "
                                 f"number >= 0, got {f!r}")
            rows.append((str(case), f))
        names = [c for c, _ in rows]
        if len(set(names)) != len(names):
            raise InputError(f"combination {self.name!r} names a case twice: {names}")
        if not rows or all(f == 0 for _, f in rows):
            raise InputError(f"combination {self.name!r} has no case with a factor above 0")
        object.__setattr__(self, "factors", tuple(rows))

    @property
    def formula(self) -> str:
        """'1.35 dead + 1.5 snow' (cases with factor 0 left out)."""
        return " + ".join(f"{f:g} {c}" for c, f in self.factors if f)

    def factor_of(self, case: str) -> float:
        return dict(self.factors).get(case, 0.0)

    def to_dict(self) -> dict:
        return {"name": self.name, "limit_state": self.limit_state, "factors": dict(self.factors),
                "formula": self.formula, "rule": self.rule}


@dataclass(frozen=True, eq=False)
class LoadSet:
    """Load cases and the combinations of them to check.

    Attributes
    ----------
    cases : tuple of LoadCase
    combinations : tuple of Combination
        Every case a combination names must be in ``cases``.
    """

    cases: tuple
    combinations: tuple

    def __post_init__(self) -> None:
        cases = tuple(self.cases)
        combos = tuple(self.combinations)
        if not cases:
            raise InputError("a load set needs at least one load case")
        if not all(isinstance(c, LoadCase) for c in cases):
            raise InputError("load cases must be LoadCase objects (see hexfem.fem.loading.load_case)")
        names = [c.name for c in cases]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise InputError(f"load case names must be unique; {dup[0]!r} is used twice")
        if not combos:
            raise InputError("a load set needs at least one combination (e.g. 'en1990')")
        cnames = [c.name for c in combos]
        dup = sorted({n for n in cnames if cnames.count(n) > 1})
        if dup:
            raise InputError(f"combination names must be unique; {dup[0]!r} is used twice")
        for comb in combos:
            bad = [c for c, _ in comb.factors if c not in names]
            if bad:
                raise InputError(f"combination {comb.name!r} names load case {bad[0]!r}, which is not "
                                 f"defined; cases: {', '.join(names)}")
        object.__setattr__(self, "cases", cases)
        object.__setattr__(self, "combinations", combos)

    @property
    def case_names(self) -> tuple:
        return tuple(c.name for c in self.cases)

    def matrix(self) -> np.ndarray:
        """(cases, combinations) factor of every case in every combination."""
        return np.array([[comb.factor_of(c.name) for comb in self.combinations] for c in self.cases]).reshape(
            len(self.cases), len(self.combinations))

    def of(self, limit_state: str) -> tuple:
        return tuple(c for c in self.combinations if c.limit_state == limit_state)

    def combination(self, name: str) -> Combination:
        for c in self.combinations:
            if c.name == name:
                return c
        raise InputError(f"combination {name!r} is not defined; combinations: "
                         f"{', '.join(c.name for c in self.combinations)}")

    def resolve(self, comb: Combination, structure) -> FaceLoads:
        """The combination's factored loads on ``structure``."""
        traction = np.zeros((structure.mesh.n_faces, 3))
        gravity = np.zeros(3)
        points = []
        for case in self.cases:
            f = comb.factor_of(case.name)
            if f:
                r = case.resolve(structure, f)
                traction += r.traction
                gravity += r.line_gravity
                points.append(r.point_loads)
        pl = np.concatenate(points) if points else np.zeros((0, 6))
        return FaceLoads(traction, pl.reshape(-1, 6), comb.name, gravity)

    def duration(self, comb: Combination) -> str:
        """The shortest load duration among the combination's cases (EN 1995-1-1, 3.1.3(2))."""
        used = [c.duration for c in self.cases if comb.factor_of(c.name)]
        return max(used, key=DURATIONS.index)

    def point_loads(self) -> np.ndarray:
        """(k, 6) every point load of every case (where the stress is concentrated)."""
        rows = [np.asarray(c.point_loads, float) for c in self.cases]
        return np.concatenate(rows).reshape(-1, 6) if rows else np.zeros((0, 6))

    def describe(self) -> dict:
        return {"cases": [c.describe() for c in self.cases],
                "combinations": [c.to_dict() for c in self.combinations]}


def en1990(cases, *, gamma_g: float = 1.35, gamma_g_inf: float = 1.0, gamma_q: float = 1.5,
           psi0: dict | None = None, sls: bool = True) -> tuple:
    """The EN 1990 combinations of ``cases`` (see the module notes).

    Parameters
    ----------
    cases : sequence of LoadCase
    gamma_g, gamma_g_inf, gamma_q : float
        Partial factors of unfavourable and favourable permanent and of variable actions.
    psi0 : dict, optional
        psi_0 by action (default :data:`PSI0`).
    sls : bool
        Add the characteristic SLS combinations.

    Returns
    -------
    tuple of Combination
    """
    cases = list(cases)
    psi = dict(PSI0)
    for k, v in (psi0 or {}).items():
        if k not in PSI0:
            raise InputError(f"psi0 is given for {k!r}; allowed: {', '.join(PSI0)}")
        psi[k] = float(v)
    for name, v in (("gamma_g", gamma_g), ("gamma_g_inf", gamma_g_inf), ("gamma_q", gamma_q)):
        if not (np.isfinite(v) and v >= 0):
            raise InputError(f"{name}={v!r} must be a finite number >= 0")
    if any(not (0 <= v <= 1) for v in psi.values()):
        raise InputError(f"psi0 values must lie in 0 .. 1, got {psi}")
    G = [c for c in cases if c.action == "permanent"]
    groups = {a: [c for c in cases if c.action == a] for a in ACTIONS[1:]}
    out = []

    def add(name, ls, terms, rule):
        out.append(Combination(name, ls, tuple(terms), rule))

    g_uls = [(c.name, gamma_g) for c in G]
    if G:
        add("ULS G", "uls", g_uls, "EN 1990 (6.10), permanent only")
    for action, alts in groups.items():
        for lead in alts:
            others = [] if action == "imposed" else [
                [None] + groups[b] for b in groups if b not in (action, "imposed") and psi[b] > 0 and groups[b]]
            for choice in itertools.product(*others):
                acc = [c for c in choice if c is not None]
                suffix = "" if not acc else " + " + " + ".join(c.name for c in acc)
                terms = g_uls + [(lead.name, gamma_q)] + [(c.name, gamma_q * psi[c.action]) for c in acc]
                add(f"ULS {lead.name}{suffix}", "uls", terms, f"EN 1990 (6.10), {lead.name} leading")
                if sls:
                    add(f"SLS {lead.name}{suffix}", "sls", [(c.name, 1.0) for c in G] + [(lead.name, 1.0)]
                        + [(c.name, psi[c.action]) for c in acc], f"EN 1990 (6.14b), {lead.name} leading")
            if action == "wind" and G:
                add(f"ULS {lead.name} (G favourable)", "uls", [(c.name, gamma_g_inf) for c in G]
                    + [(lead.name, gamma_q)], f"EN 1990 (6.10), {lead.name} leading, gamma_G,inf")
    if sls and G:
        add("SLS G", "sls", [(c.name, 1.0) for c in G], "EN 1990 (6.14b), permanent only")
    if not out:
        raise InputError("no combination can be formed: give at least one load case")
    return tuple(out)


_TERM = re.compile(r"^\s*(?:([0-9.eE+-]+)\s*\*\s*)?([A-Za-z0-9_.\-]+)\s*$")


def parse_combination(text: str) -> Combination:
    """Parse 'LIMIT:NAME=F*CASE+F*CASE' ({help})."""
    spec = str(text)
    ls, sep, rest = spec.partition(":")
    name, eq, expr = rest.partition("=")
    ls = ls.strip().lower()
    if not sep or not eq or ls not in LIMIT_STATES or not name.strip():
        raise InputError(f"combination {spec!r} must be {COMBINATION_HELP}")
    terms = []
    for part in expr.split("+"):
        m = _TERM.match(part)
        if not m:
            raise InputError(f"combination {spec!r}: term {part.strip()!r} must be F*CASE or CASE")
        try:
            f = float(m.group(1)) if m.group(1) else 1.0
        except ValueError:
            raise InputError(f"combination {spec!r}: factor {m.group(1)!r} is not a number") from None
        terms.append((m.group(2), f))
    return Combination(name.strip(), ls, tuple(terms))


parse_combination.__doc__ = parse_combination.__doc__.format(help=COMBINATION_HELP)
