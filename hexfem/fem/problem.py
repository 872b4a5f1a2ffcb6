"""The FEM problem, model-independent: structure of planar parts, supports and loads."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError
from ..validation import check_slenderness, check_span, extent
from .loadspec import SELF_WEIGHT, parse_spec
from ..net.orientation import require_consistent_orientation
from ..net.polymesh import PolyMesh
from ..net.selection import (
    SELECTOR_HELP,
    check_selector,
    corner_face_vertices,
    corner_vertices,
    parse_plane,
    select_vertices,
)

__all__ = [
    "DOF_NAMES",
    "Structure",
    "Support",
    "Loads",
    "check_support",
    "parse_support",
    "parse_dofs",
    "parse_loads",
    "GRAVITY",
]

#: Degrees of freedom of a shell node; solid nodes use the first three.
DOF_NAMES = ("ux", "uy", "uz", "rx", "ry", "rz")
#: Standard gravity in m/s^2 (acts along -z).
GRAVITY = 9.81

PART_PANEL, PART_WALL = 0, 1


@dataclass(frozen=True, eq=False)
class Structure:
    """Planar parts to analyse: every face of ``mesh`` is one flat plate.

    Attributes
    ----------
    mesh : PolyMesh
        Planar polygons (panels, and walls when fabrication geometry is present), sharing
        vertices where the parts are connected. Normals follow the face orientation.
    thickness : (F,) float
        Plate thickness of every face in m.
    material : (F,) int
        Index into ``materials`` of every face.
    materials : tuple of hexfem.materials.Material
    kind : (F,) int
        PART_PANEL (0) or PART_WALL (1).
    line_mass_segments : (k, 2, 3)
        Lines carrying lumped masses (the printed joints on their node axes), in m.
    line_mass_kg : (k,)
        Mass in kg spread uniformly along each of those lines: part of the self-weight, no
        stiffness (see :mod:`hexfem.fem.boxes`).
    joint_bodies : hexfem.fem.screwed.ScrewedJoints, optional
        The printed joints as rigid bodies on the springs of their screws (the screwed model of
        panel boxes): their stiffness adds to the shell's, their weight to the self-weight.
    """

    mesh: PolyMesh
    thickness: np.ndarray
    material: np.ndarray
    materials: tuple
    kind: np.ndarray
    line_mass_segments: np.ndarray = field(default_factory=lambda: np.zeros((0, 2, 3)))
    line_mass_kg: np.ndarray = field(default_factory=lambda: np.zeros(0))
    joint_bodies: object = None

    def __post_init__(self) -> None:
        f = self.mesh.n_faces
        t = np.broadcast_to(np.asarray(self.thickness, dtype=float), (f,)).copy()
        if not np.all(np.isfinite(t)) or np.any(t <= 0):
            raise InputError(f"thickness must be positive and finite, got min {t.min()!r} m")
        k = np.broadcast_to(np.asarray(self.kind, dtype=np.int64), (f,)).copy()
        # pressure acts against the panel normals: the panels must agree on a side
        require_consistent_orientation(self.mesh, "structure", faces=np.flatnonzero(k == PART_PANEL))
        span = extent(self.mesh.vertices[np.unique(self.mesh.face_indices)])
        check_span(span, "the structure")
        check_slenderness(span, t)
        m = np.broadcast_to(np.asarray(self.material, dtype=np.int64), (f,)).copy()
        if m.size and (m.min() < 0 or m.max() >= len(self.materials)):
            raise InputError(f"material index out of range 0 .. {len(self.materials) - 1}")
        seg = np.asarray(self.line_mass_segments, dtype=float).reshape(-1, 2, 3).copy()
        kg = np.asarray(self.line_mass_kg, dtype=float).reshape(-1).copy()
        if len(kg) != len(seg):
            raise InputError(f"line_mass_kg has {len(kg)} masses for {len(seg)} line_mass_segments")
        if not (np.all(np.isfinite(seg)) and np.all(np.isfinite(kg))) or np.any(kg < 0):
            raise InputError("lumped line masses must be finite, with masses >= 0 kg")
        if len(seg) and np.any(np.linalg.norm(seg[:, 1] - seg[:, 0], axis=1) <= 0):
            raise InputError("a lumped line mass lies on a segment of zero length")
        for name, arr in (("thickness", t), ("material", m), ("kind", k),
                          ("line_mass_segments", seg), ("line_mass_kg", kg)):
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    @classmethod
    def panels(cls, mesh: PolyMesh, *, thickness: float, material) -> "Structure":
        """Every face a panel of one thickness and material."""
        return cls(mesh, thickness, 0, (material,), PART_PANEL)

    @property
    def density(self) -> np.ndarray:
        """(F,) density of every face in kg/m^3."""
        return np.array([self.materials[i].density for i in self.material])

    @property
    def parts_mass_kg(self) -> float:
        """Mass of the plates in kg: sum of area x thickness x density."""
        return float(np.sum(self.mesh.face_areas * self.thickness * self.density))

    @property
    def mass_kg(self) -> float:
        """All of the analysed mass in kg: the plates, the lumped line masses and the joint bodies."""
        return self.parts_mass_kg + self.lumped_mass_kg

    @property
    def lumped_mass_kg(self) -> float:
        """Mass in kg carried without stiffness of its own: line masses and joint bodies."""
        bodies = 0.0 if self.joint_bodies is None else float(np.sum(self.joint_bodies.mass_kg))
        return float(self.line_mass_kg.sum()) + bodies

    def self_weight_n(self, g: float = GRAVITY) -> float:
        """Total self-weight in N: (sum of area x thickness x density + lumped masses) x g."""
        return self.mass_kg * g


@dataclass(frozen=True, eq=False)
class Support:
    """Fixed displacement components at a set of locations.

    A finite-element node is supported when it lies within ``tol`` of one of ``points``, of
    one of ``segments`` or of one of ``planes``.

    Attributes
    ----------
    fixed : tuple of 6 bool
        Which of ux, uy, uz, rx, ry, rz are fixed (solids use the first three).
    points : (k, 3)
    segments : (s, 2, 3)
        Supported lines (e.g. boundary edges: every node along them is supported).
    planes : tuple of (axis, value)
        axis 0, 1, 2 for x, y, z.
    label : str
        The selector as given, for reports.
    """

    fixed: tuple
    points: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    segments: np.ndarray = field(default_factory=lambda: np.zeros((0, 2, 3)))
    planes: tuple = ()
    label: str = ""

    def node_mask(self, nodes: np.ndarray, *, tol: float) -> np.ndarray:
        """(P,) True for nodes (P, 3) that this support holds."""
        nodes = np.asarray(nodes, dtype=float)
        mask = np.zeros(len(nodes), dtype=bool)
        if len(self.points):
            from scipy.spatial import cKDTree

            d, _ = cKDTree(self.points).query(nodes, distance_upper_bound=tol)
            mask |= np.isfinite(d)
        for a, b in self.segments:
            ab = b - a
            t = np.clip((nodes - a) @ ab / max(ab @ ab, 1e-300), 0.0, 1.0)
            mask |= np.linalg.norm(nodes - (a + t[:, None] * ab), axis=1) <= tol
        for axis, value in self.planes:
            mask |= np.abs(nodes[:, axis] - value) <= tol
        return mask


_DOF_PRESETS = {
    "pinned": (True, True, True, False, False, False),
    "clamped": (True, True, True, True, True, True),
    "fixed": (True, True, True, True, True, True),
}


def parse_dofs(text: str) -> tuple:
    """'pinned' | 'clamped' | a comma list of ux,uy,uz,rx,ry,rz -> 6 bools."""
    t = text.strip().lower()
    if t in _DOF_PRESETS:
        return _DOF_PRESETS[t]
    names = [s.strip() for s in t.split(",") if s.strip()]
    bad = [s for s in names if s not in DOF_NAMES]
    if bad or not names:
        raise InputError(
            f"support components {text!r} must be 'pinned', 'clamped' or a list of "
            f"{','.join(DOF_NAMES)}"
        )
    return tuple(name in names for name in DOF_NAMES)


def check_support(spec: str) -> None:
    """Check the syntax of a support spec 'SEL[:DOFS]' without a mesh (InputError naming it)."""
    sel, _, dofs = str(spec).partition(":")
    parse_dofs(dofs or "pinned")
    if sel.strip().lower() != "corner-edges":
        check_selector(sel, f"support {spec!r}: selector")


def parse_support(mesh: PolyMesh, spec: str, *, corners: np.ndarray | None = None) -> Support:
    """Parse 'SEL[:DOFS]' against a mesh into a :class:`Support` (DOFS default 'pinned').

    SEL is one of the vertex selectors ({help}), or 'corner-edges'. 'boundary' supports the
    whole boundary edges (every node along them); 'corner-edges' the boundary edges that join
    the vertices of one corner (the short edge cutting each triangle corner: a line support,
    free of the point-support singularity); 'corner-faces' the boundary edges of the faces
    touching a corner (each foot a panel held along its outline); the others the selected points or plane.
    ``corners`` overrides the generic corner detection (a net from the grid knows its own).
    """
    sel, _, dofs = spec.partition(":")
    fixed = parse_dofs(dofs or "pinned")
    s = sel.strip().lower()
    if s == "boundary":
        e = mesh.edges[mesh.boundary_edge_mask]
        return Support(fixed, segments=mesh.vertices[e], label=spec)
    plane = parse_plane(s)
    if plane is not None:
        select_vertices(mesh, s)  # validates that the plane meets the mesh
        return Support(fixed, planes=(plane,), label=spec)
    if s == "corner-edges":
        groups = np.asarray(corners if corners is not None else corner_vertices(mesh))
        e = mesh.edges[mesh.boundary_edge_mask]
        same = np.zeros(len(e), dtype=bool)
        for g in groups:
            same |= np.isin(e[:, 0], g) & np.isin(e[:, 1], g)
        if not same.any():
            raise InputError(f"support {spec!r}: no boundary edge joins the vertices of one corner")
        return Support(fixed, segments=mesh.vertices[e[same]], label=spec)
    if s == "corner-faces":  # each foot a face on the ground, held along its boundary edges
        ids = corner_face_vertices(mesh, corners)
        e = mesh.edges[mesh.boundary_edge_mask]
        return Support(fixed, segments=mesh.vertices[e[np.isin(e, ids).all(axis=1)]], label=spec)
    if s == "corners":
        ids = np.unique(corners if corners is not None else corner_vertices(mesh))
    else:
        ids = select_vertices(mesh, s)
    if ids.size == 0:
        raise InputError(f"support {spec!r} selects no vertex; use {SELECTOR_HELP}")
    return Support(fixed, points=mesh.vertices[ids], label=spec)


parse_support.__doc__ = parse_support.__doc__.format(help=SELECTOR_HELP)


@dataclass(frozen=True, eq=False)
class Loads:
    """Applied loads.

    Attributes
    ----------
    self_weight : bool
        Density x g over every part's volume, along ``gravity``.
    gravity : (3,)
        Acceleration vector in m/s^2 (default (0, 0, -9.81)).
    pressure : float
        Uniform pressure in Pa on every panel, acting against the panel normal (downwards on
        a horizontal panel whose normal is +z). Walls carry no pressure.
    point_loads : (k, 6)
        Rows (x, y, z, fx, fy, fz): a force in N applied at the mesh node nearest (x, y, z).
    """

    self_weight: bool = True
    gravity: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, -GRAVITY]))
    pressure: float = 0.0
    point_loads: np.ndarray = field(default_factory=lambda: np.zeros((0, 6)))

    def face_traction(self, structure: Structure) -> np.ndarray:
        """(F, 3) force per unit area of every part in N/m² (self-weight and pressure)."""
        mesh = structure.mesh
        t = np.zeros((mesh.n_faces, 3))
        if self.self_weight:
            t += (structure.density * structure.thickness)[:, None] * np.asarray(self.gravity, float)[None, :]
        if self.pressure:
            panel = structure.kind == PART_PANEL
            t -= self.pressure * panel[:, None] * np.asarray(mesh.face_normals, float)
        return t

    def describe(self) -> dict:
        """JSON-ready description (the ``loads`` key of results.json)."""
        return {
            "self_weight": bool(self.self_weight),
            "gravity_m_s2": np.asarray(self.gravity, float).tolist(),
            "pressure_pa": float(self.pressure),
            "point_loads": np.asarray(self.point_loads, float).tolist(),
        }


def parse_loads(specs: list[str] | tuple[str, ...]) -> Loads:
    """Parse 'self-weight' | 'pressure:PA' | 'point:X,Y,Z,FX,FY,FZ' (repeatable; summed).

    With no spec, self-weight alone.
    """
    if not specs:
        return Loads()
    self_weight, pressure, points = False, 0.0, []
    for spec in specs:
        try:
            kind, values = parse_spec(spec, kinds=(SELF_WEIGHT, "pressure", "point"))
        except ValueError:
            raise InputError(
                f"load {spec!r} must be 'self-weight', 'pressure:PA' or "
                "'point:X,Y,Z,FX,FY,FZ' (metres, newtons)"
            ) from None
        if kind == SELF_WEIGHT:
            self_weight = True
        elif kind == "pressure":
            pressure += values[0]
        else:
            points.append(values)
    arr = np.array(points, dtype=float).reshape(-1, 6)
    return Loads(self_weight=self_weight, pressure=pressure, point_loads=arr)
