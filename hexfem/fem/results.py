"""The model-independent result of a linear static analysis, and its JSON and VTU output."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["FemResult", "PART_KIND_NAMES"]

#: Names of the part kinds of ``cell_data['part_kind']`` (hexfem.fem.problem PART_PANEL, PART_WALL).
PART_KIND_NAMES = ("panel", "wall")


@dataclass(frozen=True, eq=False)
class FemResult:
    """Fields and diagnostics of one linear-elastic solve.

    Every model (shell, solid) returns this, so that the report, the renders and the
    accuracy studies do not care which model ran.

    Attributes
    ----------
    model : str
        'shell' or 'solid' (with the element, e.g. 'shell-mitc3', 'solid-tetp2').
    points : (P, 3)
        Node coordinates in m (for the shell, on the mid-surface).
    cells : dict[str, ndarray]
        meshio cell blocks for output, e.g. {'triangle': (T, 3)} or {'tetra10': (T, 10)}.
    displacement : (P, 3)
        Nodal displacement in m.
    reactions : (P, 3)
        Support reaction forces in N at every node (zero where unsupported).
    applied : (3,)
        Total applied load vector in N (self-weight + pressure + point loads).
    point_data : dict[str, ndarray]
        Further nodal fields for output (e.g. 'rotation' (P, 3), 'von_mises_top' (P,)).
    cell_data : dict[str, ndarray]
        Per-cell fields, aligned with the concatenation of ``cells`` blocks
        (e.g. 'von_mises_top_pa', 'von_mises_bottom_pa', 'utilisation', 'part').
    von_mises_max : float
        Largest von Mises stress in Pa (over top and bottom surfaces for shells).
    utilisation_max : float
        Largest stress / design strength.
    dofs : int
    elements : int
    timings : dict[str, float]
        Wall-clock seconds per phase ('mesh', 'assemble', 'solve', 'post').
    solver : dict
        Solver name, residual of the linear solve, and anything that tells the story
        (condition estimate, iterations).
    """

    model: str
    points: np.ndarray
    cells: dict
    displacement: np.ndarray
    reactions: np.ndarray
    applied: np.ndarray
    von_mises_max: float
    utilisation_max: float
    dofs: int
    elements: int
    point_data: dict = field(default_factory=dict)
    cell_data: dict = field(default_factory=dict)
    timings: dict = field(default_factory=dict)
    solver: dict = field(default_factory=dict)

    @property
    def reaction_total(self) -> np.ndarray:
        """(3,) sum of the support reactions in N."""
        return self.reactions.sum(axis=0)

    @property
    def equilibrium_error(self) -> float:
        """|reactions + applied| / |applied| (0 for exact equilibrium)."""
        scale = max(float(np.linalg.norm(self.applied)), 1e-300)
        return float(np.linalg.norm(self.reaction_total + self.applied) / scale)

    @property
    def max_displacement(self) -> float:
        """Largest nodal displacement magnitude in m."""
        return float(np.max(np.linalg.norm(self.displacement, axis=1))) if len(self.points) else 0.0

    def displacement_at(self, xyz) -> tuple[np.ndarray, np.ndarray]:
        """Displacement at the node nearest each point of (k, 3) ``xyz``: (nodes, (k, 3))."""
        xyz = np.atleast_2d(np.asarray(xyz, dtype=float))
        d = ((self.points[None, :, :] - xyz[:, None, :]) ** 2).sum(-1)
        nodes = np.argmin(d, axis=1)
        return self.points[nodes], self.displacement[nodes]

    def by_part_kind(self) -> dict:
        """Per part kind present ('panel', 'wall'): the largest figures in its elements.

        ``max_displacement_m`` over the nodes of the kind's elements, ``max_von_mises_pa`` and
        ``max_utilisation`` over its elements (the cell fields 'von_mises_max_pa' and
        'utilisation_max', or 'utilisation' where a model has no 'utilisation_max'), and its
        element count. Empty without a 'part_kind' cell field.
        """
        kind = self.cell_data.get("part_kind")
        if kind is None or not len(self.cells):
            return {}
        kind = np.asarray(kind)
        conn = np.concatenate([np.asarray(c).reshape(len(c), -1) for c in self.cells.values()])
        vm = np.asarray(self.cell_data.get("von_mises_max_pa", np.zeros(len(kind))))
        util = np.asarray(self.cell_data.get("utilisation_max",
                                             self.cell_data.get("utilisation", np.zeros(len(kind)))))
        u = np.linalg.norm(self.displacement, axis=1)
        out = {}
        for k in np.unique(kind):
            sel = kind == k
            name = PART_KIND_NAMES[int(k)] if 0 <= int(k) < len(PART_KIND_NAMES) else str(int(k))
            out[name] = {
                "elements": int(sel.sum()),
                "max_displacement_m": float(u[np.unique(conn[sel])].max()),
                "max_von_mises_pa": float(vm[sel].max()),
                "max_utilisation": float(util[sel].max()),
            }
        return out

    def summary(self) -> dict:
        """JSON-ready figures (the keys of results.json)."""
        return {
            "model": self.model,
            "max_displacement_m": self.max_displacement,
            "max_von_mises_pa": self.von_mises_max,
            "max_utilisation": self.utilisation_max,
            "reaction_total_n": self.reaction_total.tolist(),
            "total_load_n": self.applied.tolist(),
            "equilibrium_error": self.equilibrium_error,
            "dofs": self.dofs,
            "elements": self.elements,
            "time_s": dict(self.timings),
            "solver": dict(self.solver),
            "by_part_kind": self.by_part_kind(),
        }

    def write_vtu(self, path) -> None:
        """Write the mesh with every field to a VTU file for ParaView (atomically)."""
        import meshio

        from ..files import atomic_path

        blocks = list(self.cells.items())
        sizes = np.cumsum([0] + [len(c) for _, c in blocks])
        cell_data = {
            name: [np.asarray(v)[sizes[i] : sizes[i + 1]] for i in range(len(blocks))]
            for name, v in self.cell_data.items()
        }
        point_data = {"displacement": self.displacement, "reaction": self.reactions}
        point_data.update(self.point_data)
        mesh = meshio.Mesh(self.points, blocks, point_data=point_data, cell_data=cell_data)
        with atomic_path(path) as tmp:
            meshio.write(tmp, mesh, file_format="vtu")
