"""Load cases: self-weight, imposed, snow, wind and point loads as forces per unit area of every part.

Every load but point loads is a traction constant over each planar part (force per unit area
of the part, global axes), so one (F, 3) array describes a load case on any mesh of the
structure and its total follows from the geometry alone. Specs (the strings of ``--load``
and of a scene's ``[[analysis.load_case]]`` ``loads``; several in one case are summed):

``self-weight``
    density x thickness x g of every part (panels and walls), along -z.
``pressure:PA``
    uniform pressure on every panel against its normal (the legacy load of ``Loads``).
``imposed:PA`` / ``imposed-surface:PA``
    a vertical load per m² of plan (the panel's horizontal projection) or per m² of panel
    surface (EN 1991-1-1: roofs of category H, q_k = 0.4 kN/m² recommended, on plan).
``snow:SK_PA``
    snow on plan s = mu_1(alpha) C_e C_t s_k (EN 1991-1-3, 5.2 and Table 5.2, C_e = C_t = 1):
    mu_1 = 0.8 for panel slopes alpha up to 30 degrees, 0.8 (60 - alpha) / 30 up to 60 degrees,
    0 above; per m² of plan as imposed.
``wind:QP_PA,AZIMUTH_DEG[,CP_PRESSURE,CP_SUCTION]``
    peak velocity pressure q_p (EN 1991-1-4, 4.5) blowing towards the azimuth (degrees from +x
    towards +y), as a net pressure q_p c_p on every panel against its outward normal n (the
    panel normals oriented so that their area-weighted mean points up). The simplified
    coefficient map: with s = -n . d (d the horizontal wind direction; s > 0 on panels facing
    the wind), c_p = CP_PRESSURE s where s > 0 (default +0.8: pressure on the windward side),
    and c_p = CP_SUCTION elsewhere (default -0.5: suction on the crown and the leeward side).
    It is a documented simplification, not EN 1991-1-4's coefficients for domes (Figure 7.12):
    give the coefficients of the site's wind study where they matter.
``point:X,Y,Z,FX,FY,FZ``
    a force in N at the mesh node nearest (X, Y, Z) (within one element).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError
from .loadspec import SELF_WEIGHT, parse_spec
from .problem import GRAVITY, PART_PANEL, Loads, Structure

__all__ = [
    "ACTIONS",
    "DURATIONS",
    "DEFAULT_DURATION",
    "LOAD_HELP",
    "FaceLoads",
    "LoadCase",
    "from_loads",
    "load_case",
    "snow_shape_coefficient",
    "wind_coefficients",
    "outward_normals",
]

#: The actions a case may belong to (EN 1990: permanent G; variable Q: imposed, snow, wind).
ACTIONS = ("permanent", "imposed", "snow", "wind")
#: Load-duration classes of EN 1995-1-1, 2.3.1.2 (they set k_mod).
DURATIONS = ("permanent", "long-term", "medium-term", "short-term", "instantaneous")
#: Default load-duration class of each action (EN 1995-1-1 Table 2.2: self-weight permanent;
#: snow short-term in most national annexes; roof maintenance loads and wind short-term, the
#: conservative choice of the two the table allows for wind).
DEFAULT_DURATION = {"permanent": "permanent", "imposed": "short-term", "snow": "short-term",
                    "wind": "short-term"}
#: Wind pressure coefficients of the simplified map (windward pressure, elsewhere suction).
CP_PRESSURE, CP_SUCTION = 0.8, -0.5

LOAD_HELP = ("'self-weight', 'pressure:PA', 'imposed:PA' (on plan), 'imposed-surface:PA', "
             "'snow:SK_PA', 'wind:QP_PA,AZIMUTH_DEG[,CP_PRESSURE,CP_SUCTION]' or "
             "'point:X,Y,Z,FX,FY,FZ' (metres, newtons, pascals)")


@dataclass(frozen=True, eq=False)
class FaceLoads:
    """A load resolved on a structure: a traction per part and point loads.

    Attributes
    ----------
    traction : (F, 3)
        Force per unit area of every part in N/m², global axes.
    point_loads : (k, 6)
        Rows (x, y, z, fx, fy, fz).
    name : str
    line_gravity : (3,)
        Acceleration of the structure's lumped line masses (joints): the factored gravity of
        the cases with self-weight (zero without).
    """

    traction: np.ndarray
    point_loads: np.ndarray = field(default_factory=lambda: np.zeros((0, 6)))
    name: str = ""
    line_gravity: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def face_traction(self, structure: Structure) -> np.ndarray:
        """(F, 3) traction of every part of ``structure`` (the one this was resolved on)."""
        t = np.asarray(self.traction, dtype=float)
        if t.shape != (structure.mesh.n_faces, 3):
            raise InputError(f"loads {self.name!r} were resolved on {len(t)} parts, the structure has "
                             f"{structure.mesh.n_faces}")
        return t

    def total(self, structure: Structure) -> np.ndarray:
        """(3,) resultant in N: tractions times part areas, the point forces and the weight of
        the structure's lumped line masses."""
        return _total(self.face_traction(structure), self.point_loads, structure, self.line_gravity)

    def describe(self) -> dict:
        return {"name": self.name, "point_loads": np.asarray(self.point_loads, float).tolist()}


def _total(traction, point_loads, structure, line_gravity=None) -> np.ndarray:
    out = (np.asarray(traction) * structure.mesh.face_areas[:, None]).sum(axis=0)
    if len(point_loads):
        out = out + np.asarray(point_loads, float)[:, 3:6].sum(axis=0)
    if line_gravity is not None:  # the lumped line masses (joints) of the structure
        lumped = getattr(structure, "lumped_mass_kg", None)
        kg = float(np.sum(getattr(structure, "line_mass_kg", 0.0))) if lumped is None else float(lumped)
        out = out + kg * np.asarray(line_gravity, float)
    return out


def outward_normals(structure: Structure) -> np.ndarray:
    """(F, 3) unit part normals, flipped if needed so that the panels' mean normal points up."""
    n = np.asarray(structure.mesh.face_normals, dtype=float)
    panel = structure.kind == PART_PANEL
    mean_z = float(np.sum(structure.mesh.face_areas[panel] * n[panel, 2]))
    return -n if mean_z < 0 else n


def snow_shape_coefficient(slope_deg) -> np.ndarray:
    """mu_1 of EN 1991-1-3 Table 5.2: 0.8 up to 30 degrees, linear to 0 at 60 degrees."""
    a = np.asarray(slope_deg, dtype=float)
    return np.clip(0.8 * (60.0 - a) / 30.0, 0.0, 0.8)


def wind_coefficients(normals: np.ndarray, azimuth_deg: float, *, cp_pressure: float = CP_PRESSURE,
                      cp_suction: float = CP_SUCTION) -> np.ndarray:
    """(F,) net pressure coefficient of every part of the simplified map (see the module notes)."""
    b = np.radians(float(azimuth_deg))
    d = np.array([np.cos(b), np.sin(b), 0.0])
    s = -np.asarray(normals, float) @ d
    return np.where(s > 0, cp_pressure * s, cp_suction)


@dataclass(frozen=True, eq=False)
class LoadCase:
    """One load case: what acts, which action it belongs to, how long it lasts.

    Attributes
    ----------
    name : str
    action : {'permanent', 'imposed', 'snow', 'wind'}
        EN 1990's category: sets the partial factor and the combination factors psi.
    duration : str
        EN 1995-1-1 load-duration class (one of :data:`DURATIONS`); sets k_mod.
    specs : tuple of str
        The load specs as given (see the module notes), summed.
    self_weight : bool
    gravity : (3,)
    pressure, imposed_plan, imposed_surface, snow : float
        Pa (see the module notes).
    wind : tuple of (q_p, azimuth_deg, cp_pressure, cp_suction)
    point_loads : (k, 6)
    """

    name: str
    action: str
    duration: str
    specs: tuple = ()
    self_weight: bool = False
    gravity: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, -GRAVITY]))
    pressure: float = 0.0
    imposed_plan: float = 0.0
    imposed_surface: float = 0.0
    snow: float = 0.0
    wind: tuple = ()
    point_loads: np.ndarray = field(default_factory=lambda: np.zeros((0, 6)))

    def face_traction(self, structure: Structure) -> np.ndarray:
        """(F, 3) force per unit area of every part in N/m² (global axes)."""
        mesh = structure.mesh
        F = mesh.n_faces
        t = np.zeros((F, 3))
        panel = (structure.kind == PART_PANEL).astype(float)
        if self.self_weight:
            t += (structure.density * structure.thickness)[:, None] * np.asarray(self.gravity, float)[None, :]
        n = np.asarray(mesh.face_normals, dtype=float)
        if self.pressure:
            t -= self.pressure * panel[:, None] * n
        nz = np.abs(n[:, 2])
        down = np.array([0.0, 0.0, -1.0])
        if self.imposed_plan:
            t += (self.imposed_plan * nz * panel)[:, None] * down
        if self.imposed_surface:
            t += (self.imposed_surface * panel)[:, None] * down
        if self.snow:
            slope = np.degrees(np.arccos(np.clip(nz, 0.0, 1.0)))
            t += (self.snow * snow_shape_coefficient(slope) * nz * panel)[:, None] * down
        if self.wind:
            out = outward_normals(structure)
            for qp, az, cpw, cpl in self.wind:
                cp = wind_coefficients(out, az, cp_pressure=cpw, cp_suction=cpl)
                t -= (qp * cp * panel)[:, None] * out
        return t

    def total(self, structure: Structure) -> np.ndarray:
        """(3,) resultant in N from the structure's geometry (lumped line masses included)."""
        g = np.asarray(self.gravity, float) if self.self_weight else None
        return _total(self.face_traction(structure), self.point_loads, structure, g)

    def resolve(self, structure: Structure, factor: float = 1.0) -> FaceLoads:
        """The case times ``factor`` as FaceLoads on ``structure``."""
        pl = np.asarray(self.point_loads, float).copy()
        pl[:, 3:] *= factor
        g = factor * np.asarray(self.gravity, float) if self.self_weight else np.zeros(3)
        return FaceLoads(factor * self.face_traction(structure), pl, self.name, g)

    def describe(self) -> dict:
        """JSON-ready description."""
        return {"name": self.name, "action": self.action, "duration": self.duration,
                "loads": list(self.specs)}


def load_case(name: str, specs, *, action: str | None = None, duration: str | None = None) -> LoadCase:
    """Parse load specs (see the module notes) into one :class:`LoadCase`.

    Parameters
    ----------
    name : str
        A word naming the case (combinations refer to it).
    specs : sequence of str
        Summed.
    action : str, optional
        Default: 'permanent' when the case is self-weight alone, else 'snow' / 'wind' when
        every spec is one, else 'imposed'.
    duration : str, optional
        Default: :data:`DEFAULT_DURATION` of the action.
    """
    if not isinstance(name, str) or not name.strip() or any(c in name for c in " +*=:,"):
        raise InputError(f"load case name {name!r} is not allowed; give a word (no spaces or + * = : ,)")
    if isinstance(specs, str):
        specs = [specs]
    specs = tuple(specs)
    if not specs:
        raise InputError(f"load case {name!r} has no loads; give e.g. {LOAD_HELP}")
    kinds = []
    sw = False
    p = qp = qs = s = 0.0
    wind, points = [], []
    for spec in specs:
        if not isinstance(spec, str):
            raise InputError(f"load case {name!r}: a load must be a string, got {spec!r}")
        try:
            kind, values = parse_spec(spec)
            if (kind == "snow" and values[0] < 0) or (kind == "wind" and values[0] < 0):
                raise ValueError(spec)
        except ValueError:
            raise InputError(f"load {spec!r} of case {name!r} must be {LOAD_HELP}") from None
        if kind == SELF_WEIGHT:
            sw = True
        elif kind == "pressure":
            p += values[0]
        elif kind in ("imposed", "imposed-plan"):
            qp += values[0]
        elif kind == "imposed-surface":
            qs += values[0]
        elif kind == "snow":
            s += values[0]
        elif kind == "wind":
            wind.append(values if len(values) == 4 else (*values, CP_PRESSURE, CP_SUCTION))
        else:
            points.append(values)
        kinds.append(kind)
    if action is None:
        if set(kinds) == {"self-weight"}:
            action = "permanent"
        elif set(kinds) == {"snow"}:
            action = "snow"
        elif set(kinds) == {"wind"}:
            action = "wind"
        else:
            action = "imposed"
    if action not in ACTIONS:
        raise InputError(f"action {action!r} of load case {name!r} is not allowed; use one of {', '.join(ACTIONS)}")
    duration = DEFAULT_DURATION[action] if duration is None else duration
    if duration not in DURATIONS:
        raise InputError(f"duration {duration!r} of load case {name!r} is not allowed; use one of "
                         f"{', '.join(DURATIONS)}")
    return LoadCase(name=name, action=action, duration=duration, specs=specs, self_weight=sw, pressure=p,
                    imposed_plan=qp, imposed_surface=qs, snow=s, wind=tuple(wind),
                    point_loads=np.array(points, dtype=float).reshape(-1, 6))


def from_loads(loads: Loads, name: str = "loads") -> LoadCase:
    """The legacy :class:`~hexfem.fem.problem.Loads` as one load case (action from its content)."""
    specs = (["self-weight"] if loads.self_weight else []) + (
        [f"pressure:{loads.pressure!r}"] if loads.pressure else []) + [
        "point:" + ",".join(repr(float(v)) for v in row) for row in np.asarray(loads.point_loads, float)]
    if not specs:
        raise InputError("the loads are empty: no self-weight, pressure or point load")
    case = load_case(name, specs)
    if loads.self_weight:
        case = LoadCase(**{**case.__dict__, "gravity": np.asarray(loads.gravity, float)})
    return case
