"""Joint sub-model: a solid (TetP2) model of one vertex region, driven by the global shell.

What it is: a *displacement-driven sub-model* (also called cut-boundary displacement or
"zooming" analysis). The panels meeting at one vertex of the structure are cut by a circle of
radius R around the vertex (in each panel's plane), meshed as a thin solid of quadratic
tetrahedra through the thickness — with bolt holes if asked — and solved under their own
weight with the displacement of the global shell model prescribed on the cut: at a point
``x + z n`` of the cut face (``x`` on the mid-surface, ``z`` through the thickness) the solid
moves by ``u(x) + theta(x) x (z n)``, the shell's own kinematics. Nothing else of the
structure is modelled, so the detail costs a few ten thousand DOFs instead of a solid
pavilion.

Valid while the global model is stiff-equivalent to the detail outside the cut (holes much
smaller than R), and read away from the cut: the prescribed shell kinematics (no
through-thickness strain) disturb the solid within a few thicknesses of it (St Venant), so
the stresses reported leave out a band of ``band`` (default two thicknesses or two elements)
along the cut.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError
from ..net.polymesh import PolyMesh
from ..gmsh_session import gmsh_session
from .problem import Loads, Structure
from .results import FemResult

__all__ = ["JointSubmodel", "joint_submodel", "critical_joint", "shell_field_at", "submodel_sizes"]

#: Growth of the sub-models' element size away from a hole's rim (m per m). The hole's stress
#: peak then converges with the mesh size: on the cantilever's box joint (bench/
#: study_submodel_mesh.py, h from 50 to 9 mm) within 2.2 % of the mean of four 6 mm runs (which
#: spread 2.3 %), at 2.2x the DOFs of the ungraded default; 0.3 within 3.2 % at 3.9x, 1.0 not
#: (-8.9 % to +7.7 %), and without grading gmsh's sizes between a 0.8 mm rim and the pieces'
#: corners leave the ligament to a wall's edge one element or none (-11.7 % to +7.7 %).
HOLE_GRADING = 0.5

log = logging.getLogger("hexfem")


@dataclass(frozen=True, eq=False)
class JointSubmodel:
    """A solved joint sub-model.

    Attributes
    ----------
    vertex : int
        The structure's vertex at the centre.
    centre : (3,)
    radius : float
        Cut radius R in m.
    band : float
        Width in m of the band along the cut left out of the stresses reported.
    result : FemResult
        The solid sub-model ('submodel-tetp2'): nodal 'von_mises_pa', 'prescribed' (1 on the
        cut), 'zeta' (through-thickness position, -1/2 bottom .. 1/2 top); cell
        'von_mises_max_pa', 'part' (the structure's face).
    summary : dict
        JSON-ready figures: the sub-model's largest von Mises stress away from the cut, the
        global shell's in the same region, their ratio, the stress at the holes, counts and
        times.
    """

    vertex: int
    centre: np.ndarray
    radius: float
    band: float
    result: FemResult
    summary: dict = field(default_factory=dict)


# ---------------------------------------------------------------------- shell field
def shell_field_at(result: FemResult, xyz, *, candidates: int = 12) -> tuple[np.ndarray, np.ndarray]:
    """Displacement and rotation of a shell result at points of its mid-surface.

    Bilinear interpolation in the quad that contains each point (inverse map by Newton
    iterations in the element's plane, among the ``candidates`` elements with the nearest
    centres). Points may lie a little off the mid-surface (up to 5 % of an element, e.g.
    at folds): they take the value at their projection.

    Returns
    -------
    u : (k, 3) m
    theta : (k, 3) rad
    """
    from scipy.spatial import cKDTree

    if "quad" not in result.cells or "rotation" not in result.point_data:
        raise InputError(f"the global result must be a shell result (quads with rotations), got {result.model!r}")
    xyz = np.atleast_2d(np.asarray(xyz, dtype=float))
    conn = np.asarray(result.cells["quad"])
    X = np.asarray(result.points)[conn]  # (T, 4, 3)
    k = min(candidates, len(conn))
    _, cand = cKDTree(X.mean(axis=1)).query(xyz, k=k)
    cand = cand.reshape(len(xyz), k)
    Xc = X[cand]  # (n, k, 4, 3)
    xi = np.zeros(cand.shape)
    eta = np.zeros(cand.shape)
    sx = np.array([-1.0, 1.0, 1.0, -1.0])
    sy = np.array([-1.0, -1.0, 1.0, 1.0])
    for _ in range(12):
        N = 0.25 * (1 + sx * xi[..., None]) * (1 + sy * eta[..., None])  # (n, k, 4)
        dxi = 0.25 * sx * (1 + sy * eta[..., None])
        deta = 0.25 * sy * (1 + sx * xi[..., None])
        r = np.einsum("nka,nkai->nki", N, Xc) - xyz[:, None, :]
        J = np.stack([np.einsum("nka,nkai->nki", dxi, Xc), np.einsum("nka,nkai->nki", deta, Xc)], axis=-1)
        JtJ = np.einsum("nkia,nkib->nkab", J, J)
        Jtr = np.einsum("nkia,nki->nka", J, r)
        step = np.linalg.solve(JtJ + 1e-300 * np.eye(2), Jtr[..., None])[..., 0]
        xi -= step[..., 0]
        eta -= step[..., 1]
    N = 0.25 * (1 + sx * xi[..., None]) * (1 + sy * eta[..., None])
    gap = np.linalg.norm(np.einsum("nka,nkai->nki", N, Xc) - xyz[:, None, :], axis=2)
    size = np.linalg.norm(Xc[:, :, 2] - Xc[:, :, 0], axis=2)
    score = np.maximum(np.abs(xi), np.abs(eta)) + gap / np.maximum(size, 1e-300)
    best = np.argmin(score, axis=1)
    rows = np.arange(len(xyz))
    if np.any(score[rows, best] > 1.05):  # 5 % of an element: points a little off the surface
        bad = int(np.argmax(score[rows, best]))
        raise InputError(f"point {xyz[bad].round(6).tolist()} lies outside the global shell mesh")
    xb = np.clip(xi[rows, best], -1.0, 1.0)[:, None]
    eb = np.clip(eta[rows, best], -1.0, 1.0)[:, None]
    Nb = 0.25 * (1 + sx * xb) * (1 + sy * eb)  # (n, 4)
    nodes = conn[cand[rows, best]]  # (n, 4)
    u = np.einsum("na,nai->ni", Nb, np.asarray(result.displacement)[nodes])
    th = np.einsum("na,nai->ni", Nb, np.asarray(result.point_data["rotation"])[nodes])
    return u, th


# ---------------------------------------------------------------------- geometry
def _sector_pieces(mesh: PolyMesh, v: int, radius: float, arc_step: float):
    """Sectors of radius R of every face at vertex v: a PolyMesh of planar pieces.

    Returns the pieces, the source face of each piece, and the (s, 2, 3) arc segments (the
    cut).
    """
    faces = mesh.faces
    at = [f for f in range(mesh.n_faces) if v in faces[f]]
    if not at:
        raise InputError(f"vertex {v} belongs to no face")
    centre = mesh.vertices[v]
    verts = [centre]
    key = {("v",): 0}
    polys, arcs, src = [], [], []

    def point_on_edge(a, b):
        k = ("e", min(a, b), max(a, b))
        if k not in key:
            d = mesh.vertices[b] - mesh.vertices[a]
            length = float(np.linalg.norm(d))
            if radius > 0.8 * length:
                raise InputError(
                    f"radius={radius:.4g} m is too large for vertex {v}: its edge to vertex {b} is "
                    f"{length:.4g} m long (use at most 0.8 of the shortest edge)"
                )
            key[k] = len(verts)
            verts.append(centre + radius * d / length)
        return key[k]

    n = mesh.face_normals
    for f in at:
        loop = list(faces[f])
        i = loop.index(v)
        nxt, prv = loop[(i + 1) % len(loop)], loop[i - 1]
        p1, p2 = point_on_edge(v, nxt), point_on_edge(v, prv)
        ids, seg = corner_sector(verts, centre, p1, p2, n[f], radius, arc_step, face=f, vertex=v)
        polys.append(ids)
        src.append(f)
        arcs += seg
    pieces = PolyMesh.from_faces(np.asarray(verts), polys)
    return pieces, np.asarray(src, dtype=np.int64), np.asarray(arcs)


def corner_sector(verts, centre, p1, p2, normal, radius, arc_step, *, face, vertex):
    """The sector polygon of a face's corner at ``centre`` between its edge points ``p1`` and
    ``p2`` (indices into ``verts``, the centre at index 0), cut by an arc of ``radius``
    (:func:`arc_polygon`); a reflex or straight corner is refused."""
    a, b = verts[p1] - centre, verts[p2] - centre
    ang = float(np.arctan2(np.dot(np.cross(a, b), normal), np.dot(a, b)))
    if ang <= 0:
        ang += 2 * np.pi
    if ang > np.pi * (1 - 1e-9):
        raise InputError(f"face {face} has a reflex or straight corner at vertex {vertex}; cannot cut a joint there")
    return arc_polygon(verts, 0, p1, p2, ang, normal, radius, arc_step)


def arc_polygon(verts: list, c: int, p1: int, p2: int, angle: float, normal, radius: float, arc_step: float):
    """A circular sector c, p1, (arc points), p2 about ``normal``: appends the arc's points to ``verts``
    (a list of (3,) points) and returns its vertex ids and its arc segments."""
    centre = np.asarray(verts[c], float)
    m = max(2, int(np.ceil(angle / arc_step)))
    a = np.asarray(verts[p1], float) - centre
    e1 = a / np.linalg.norm(a)
    e2 = np.cross(normal, e1)
    ids = [c, p1]
    for j in range(1, m):
        t = angle * j / m
        ids.append(len(verts))
        verts.append(centre + radius * (np.cos(t) * e1 + np.sin(t) * e2))
    ids.append(p2)
    P = np.asarray(verts)
    return ids, [(P[ids[j]], P[ids[j + 1]]) for j in range(1, len(ids) - 1)]


def _mesh_pieces(pieces: PolyMesh, *, mesh_size: float, holes, hole_grading: float = HOLE_GRADING):
    """gmsh triangles of the pieces' mid-surfaces (with circular holes) as a MidSurface.

    Each hole has 16 segments around; with ``hole_grading`` > 0 the element size grows from
    the holes' rims by that much per metre of distance up to ``mesh_size`` (a gmsh distance /
    threshold field), else gmsh interpolates the sizes between the rims and the pieces' corners.
    """
    from .solid_mesh import MidSurface, gmsh_triangles

    hole_c, hole_r, hole_f = holes
    with gmsh_session() as gmsh:
        geo = gmsh.model.geo
        for i, (x, y, z) in enumerate(pieces.vertices):
            geo.addPoint(float(x), float(y), float(z), mesh_size, i + 1)
        edges = pieces.edges
        for e, (a, b) in enumerate(edges):
            geo.addLine(int(a) + 1, int(b) + 1, e + 1)
        he, hee = pieces.halfedges, pieces.halfedge_edge
        signed = np.where(edges[hee, 0] == he[:, 0], 1, -1) * (hee + 1)
        frames = _frames(pieces)
        tag = pieces.n_vertices + 1
        ctag = len(edges) + 1
        loops_of = {f: [] for f in range(pieces.n_faces)}
        for c, r, f in zip(hole_c, hole_r, hole_f):
            lc = min(mesh_size, r * np.pi / 8)  # 16 segments around a hole
            geo.addPoint(*map(float, c), lc, tag)
            centre = tag
            tag += 1
            ring = []
            for k in range(4):
                t = k * np.pi / 2
                p = c + r * (np.cos(t) * frames[f, 0] + np.sin(t) * frames[f, 1])
                geo.addPoint(*map(float, p), lc, tag)
                ring.append(tag)
                tag += 1
            arcs = []
            for k in range(4):
                geo.addCircleArc(ring[k], centre, ring[(k + 1) % 4], ctag)
                arcs.append(ctag)
                ctag += 1
            loops_of[int(f)].append(arcs)
        ltag = 1
        for f in range(pieces.n_faces):
            loops = [geo.addCurveLoop(signed[pieces.face_offsets[f]: pieces.face_offsets[f + 1]].tolist(), ltag)]
            ltag += 1
            for arcs in loops_of[f]:
                loops.append(geo.addCurveLoop(arcs, ltag))
                ltag += 1
            geo.addPlaneSurface(loops, f + 1)
        geo.synchronize()
        rims = [a for f in range(pieces.n_faces) for arcs in loops_of[f] for a in arcs]
        if hole_grading > 0 and rims:
            lc_min = float(min(mesh_size, np.pi / 8 * float(np.min(hole_r))))
            field = gmsh.model.mesh.field
            dist = field.add("Distance")
            field.setNumbers(dist, "CurvesList", rims)
            field.setNumber(dist, "Sampling", 40)
            grade = field.add("Threshold")
            field.setNumber(grade, "InField", dist)
            field.setNumber(grade, "SizeMin", lc_min)
            field.setNumber(grade, "SizeMax", mesh_size)
            field.setNumber(grade, "DistMin", 0.0)
            field.setNumber(grade, "DistMax", (mesh_size - lc_min) / hole_grading)
            field.setAsBackgroundMesh(grade)
        gmsh.option.setNumber("Mesh.MeshSizeMax", mesh_size)
        gmsh.option.setNumber("Mesh.MeshSizeFromCurvature", 0)
        gmsh.option.setNumber("Mesh.Algorithm", 6)
        try:
            gmsh.model.mesh.generate(2)
        except Exception as exc:  # gmsh raises bare Exception
            raise InputError(f"gmsh could not mesh the joint region: {exc}") from None
        points, _, tris, part = gmsh_triangles(gmsh, range(pieces.n_faces), where="in the joint region")
    triangles = np.concatenate(tris)
    part = np.concatenate(part)
    used = np.unique(triangles)
    renum = np.full(len(points), -1, dtype=np.int64)
    renum[used] = np.arange(used.size)
    points, triangles = points[used], renum[triangles]
    p = points[triangles]
    nrm = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    flip = np.einsum("ij,ij->i", nrm, pieces.face_normals[part]) < 0
    triangles[flip] = triangles[flip][:, [0, 2, 1]]
    from scipy.spatial import cKDTree

    _, vn = cKDTree(points).query(pieces.vertices)
    return MidSurface(points, triangles, part, vn.astype(np.int64))


def _frames(mesh: PolyMesh) -> np.ndarray:
    from .meshing import part_frames

    return part_frames(mesh)


def _holes_in(holes, pieces: PolyMesh, src: np.ndarray, structure: Structure, centre, radius, band):
    """The holes (centre, diameter, face) that lie inside the pieces, clear of the cut band."""
    if holes is None:
        return np.zeros((0, 3)), np.zeros(0), np.zeros(0, dtype=np.int64)
    def get(name, dtype):
        return np.asarray(holes[name] if isinstance(holes, dict) else getattr(holes, name), dtype=dtype)

    try:
        c, d, f = get("center", float), get("diameter", float), get("part", np.int64)
    except (TypeError, KeyError, AttributeError, ValueError):
        raise InputError(
            "holes must have center (k, 3), diameter (k,) and part (k,) (e.g. hexfem.fabrication.Holes)"
        ) from None
    c, d, f = c.reshape(-1, 3), d.reshape(-1), f.reshape(-1)
    if not (len(c) == len(d) == len(f)):
        raise InputError("holes: center, diameter and part must have the same length")
    out_c, out_r, out_f = [], [], []
    n = structure.mesh.face_normals
    for ci, di, fi in zip(c, d, f):
        if fi not in src:
            continue
        piece = int(np.flatnonzero(src == fi)[0])
        # the hole axis point on the mid-surface plane of its face
        x = ci - np.dot(ci - structure.mesh.vertices[structure.mesh.faces[fi][0]], n[fi]) * n[fi]
        r = float(np.linalg.norm(x - centre))
        if r + 0.5 * di > radius - band or not _inside_piece(pieces, piece, x, 0.5 * di):
            continue
        out_c.append(x)
        out_r.append(0.5 * di)
        out_f.append(piece)
    return np.asarray(out_c).reshape(-1, 3), np.asarray(out_r), np.asarray(out_f, dtype=np.int64)


def _inside_piece(pieces: PolyMesh, f: int, x, margin: float) -> bool:
    fr = _frames(pieces)[f]
    poly = pieces.vertices[pieces.faces[f]]
    uv = (poly - x) @ fr[:2].T
    m = len(uv)
    for i in range(m):
        a, b = uv[i], uv[(i + 1) % m]
        e = b - a
        # signed distance of the hole centre (origin) from the edge, inside is positive (CCW)
        dist = (e[0] * (0 - a[1]) - e[1] * (0 - a[0])) / np.linalg.norm(e)
        if dist < margin:
            return False
    return True


# ---------------------------------------------------------------------- the sub-model
def critical_joint(structure: Structure, result: FemResult, *, interior: bool = True,
                   allowed: np.ndarray | None = None) -> int:
    """The vertex whose surroundings carry the largest nodal von Mises stress of a result.

    ``interior``: only vertices shared by three faces (the joints of a hexagon net).
    ``allowed``: optional (N,) bool mask of the vertices that may be chosen (e.g. those
    where no panel has a reflex corner, which the sub-model cannot cut).
    """
    from scipy.spatial import cKDTree

    from .adapt import von_mises_nodal

    mesh = structure.mesh
    count = np.bincount(mesh.face_indices, minlength=mesh.n_vertices)
    ok = count >= 3 if interior else count >= 1
    if allowed is not None:
        ok &= np.asarray(allowed, dtype=bool)
    cand = np.flatnonzero(ok)
    if cand.size == 0:
        raise InputError("the structure has no vertex shared by three faces (no joint)"
                         + (" among the allowed vertices" if allowed is not None else ""))
    vm = von_mises_nodal(result)
    r = 0.25 * float(np.min(mesh.edge_lengths))
    tree = cKDTree(np.asarray(result.points))
    best = [max((vm[i] for i in tree.query_ball_point(mesh.vertices[v], r)), default=0.0) for v in cand]
    return int(cand[int(np.argmax(best))])


def joint_submodel(
    structure: Structure,
    global_result: FemResult,
    vertex: int,
    *,
    loads: Loads | None = None,
    radius: float | None = None,
    mesh_size: float | None = None,
    holes=None,
    band: float | None = None,
    arc_step_deg: float = 10.0,
    hole_grading: float = HOLE_GRADING,
) -> JointSubmodel:
    """Solve a displacement-driven TetP2 sub-model of the region around one vertex.

    Parameters
    ----------
    structure : Structure
        The structure of the global analysis.
    global_result : FemResult
        Its shell result (quads, displacements, rotations): the cut's prescribed motion.
    vertex : int
        The joint at the centre (see :func:`critical_joint`).
    loads : Loads, optional
        Loads inside the region: self-weight and pressure act on the pieces (default
        self-weight alone); point loads are not carried over.
    radius : float, optional
        Cut radius R in m (default half the shortest edge at the vertex).
    mesh_size : float, optional
        In-plane size of the tetrahedra in m (default three thicknesses, at most R / 6;
        holes get 16 segments around).
    holes : optional
        Bolt holes to model: an object with ``center`` (k, 3), ``diameter`` (k,) and
        ``part`` (k,) (the structure's face), such as ``Fabrication.parts.panels.holes``, or
        a dict of those. Holes outside the region or in the band along the cut are left out.
    band : float, optional
        Band along the cut left out of the reported stresses (default two thicknesses or two
        elements, the larger: the shell kinematics on the cut disturb the solid over about
        a thickness, spread by the mesh over about an element).
    arc_step_deg : float
        Angle between the straight segments approximating the cut circle.
    hole_grading : float
        Growth of the element size away from the holes' rims (:data:`HOLE_GRADING`; 0: none).

    Returns
    -------
    JointSubmodel
    """
    from skfem import Basis, ElementTetP2, MeshTet

    from .solid import solid_nodes
    from .solid_mesh import extrude_mid_surface

    t_start = time.perf_counter()
    if not isinstance(structure, Structure):
        raise InputError(f"structure must be a Structure, got {type(structure).__name__}")
    mesh = structure.mesh
    if not (0 <= int(vertex) < mesh.n_vertices):
        raise InputError(f"vertex={vertex!r} is not a vertex of the structure (0 .. {mesh.n_vertices - 1})")
    v = int(vertex)
    loads = Loads() if loads is None else loads
    edges_at = mesh.edges[np.any(mesh.edges == v, axis=1)]
    shortest = float(np.min(np.linalg.norm(mesh.vertices[edges_at[:, 0]] - mesh.vertices[edges_at[:, 1]], axis=1)))
    R = 0.5 * shortest if radius is None else float(radius)
    if not (np.isfinite(R) and R > 0):
        raise InputError(f"radius={radius!r} must be a positive length in m")
    faces_at = [f for f in range(mesh.n_faces) if v in mesh.faces[f]]
    h, band, grading = submodel_sizes(structure.thickness[faces_at], R, mesh_size=mesh_size, band=band,
                                      hole_grading=hole_grading)

    timings = {}
    t0 = time.perf_counter()
    pieces, src, arcs = _sector_pieces(mesh, v, R, np.radians(arc_step_deg))
    centre = mesh.vertices[v]
    hc, hr, hf = _holes_in(holes, pieces, src, structure, centre, R, band)
    mid = _mesh_pieces(pieces, mesh_size=h, holes=(hc, hr, hf), hole_grading=grading)
    thick = structure.thickness[src]
    solid = extrude_mid_surface(mid, pieces.face_normals, thick, layers=1)
    tm = MeshTet(np.ascontiguousarray(solid.points.T), np.ascontiguousarray(solid.tets.T))
    sb = Basis(tm, ElementTetP2(), intorder=2)
    nodes = solid_nodes(solid, tm, sb)
    timings["mesh"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    K, f, lam, mu, mat = _region_system(loads, structure, src, solid, tm, sb, thick)
    strength = np.array([m.strength for m in structure.materials])[mat]
    n = sb.N
    applied = f.sum(axis=0)
    timings["assemble"] = time.perf_counter() - t0

    # ------------------------------------------------------------------ the cut
    t0 = time.perf_counter()
    proj = nodes.proj
    on_cut, u, lin = _driven_by_shell(K, f, nodes, arcs, R, global_result)
    timings["solve"] = time.perf_counter() - t0

    # ------------------------------------------------------------------ stresses
    t0 = time.perf_counter()
    r = (K @ u - f.ravel()).reshape(-1, 3)
    r[~on_cut] = 0.0
    u3 = u.reshape(-1, 3)
    vm_c, vm_nodes = _nodal_von_mises(tm, sb, u3, lam, mu)
    timings["post"] = time.perf_counter() - t0

    # ------------------------------------------------------------------ figures
    dist = np.linalg.norm(proj - centre, axis=1)
    inner = dist <= R - band
    from .adapt import von_mises_nodal

    gvm = von_mises_nodal(global_result)
    gd = np.linalg.norm(np.asarray(global_result.points) - centre, axis=1)
    g_inner = gd <= R - band
    sub_max = float(vm_nodes[inner].max()) if np.any(inner) else 0.0
    glob_max = float(gvm[g_inner].max()) if np.any(g_inner) else 0.0
    hole_vm = []
    for c, rr in zip(hc, hr):
        near = np.linalg.norm(proj - c, axis=1) <= rr * 1.05
        hole_vm.append(float(vm_nodes[near].max()) if np.any(near) else 0.0)
    res = FemResult(
        model="submodel-tetp2",
        points=nodes.points,
        cells={"tetra10": sb.element_dofs.T.copy()},
        displacement=u3,
        reactions=r,
        applied=applied,
        von_mises_max=sub_max,
        utilisation_max=float((vm_c.max(axis=1) / strength).max()),
        dofs=int(3 * n),
        elements=int(tm.t.shape[1]),
        point_data={"von_mises_pa": vm_nodes, "prescribed": on_cut.astype(float), "zeta": nodes.zeta.copy()},
        cell_data={"von_mises_max_pa": vm_c.max(axis=1), "part": src[solid.tet_part]},
        timings=timings,
        solver=lin.to_dict(),
    )
    summary = {
        "kind": "displacement-driven solid sub-model (TetP2, one prism layer split into tetrahedra): the "
                "global shell's displacement and rotation prescribed on the cut, own weight inside",
        "vertex": v,
        "centre_m": centre.tolist(),
        "radius_m": R,
        "band_m": band,
        "mesh_size_m": h,
        "hole_grading": grading,
        "faces": [int(x) for x in src],
        "holes": int(len(hc)),
        "hole_diameters_m": (2 * hr).tolist(),
        "dofs": res.dofs,
        "prescribed_nodes": int(on_cut.sum()),
        "max_von_mises_pa": sub_max,
        "global_max_von_mises_pa": glob_max,
        "stress_ratio_to_global": sub_max / glob_max if glob_max > 0 else None,
        "max_von_mises_at_holes_pa": hole_vm,
        "equilibrium_error": _cut_equilibrium_error(r, applied),
        "backward_error": lin.info.get("backward_error"),
        "time_s": dict(timings, total=time.perf_counter() - t_start),
    }
    log.info("joint sub-model at vertex %d: R = %.3g m, %d DOFs, %d holes, max von Mises %.4g Pa (global %.4g Pa)",
             v, R, res.dofs, len(hc), sub_max, glob_max)
    return JointSubmodel(vertex=v, centre=centre.copy(), radius=R, band=band, result=res, summary=summary)


def submodel_sizes(thickness, radius: float, *, mesh_size: float | None = None, band: float | None = None,
                   hole_grading: float = HOLE_GRADING) -> tuple[float, float, float]:
    """The mesh size h, the band and the hole grading of a joint sub-model of radius R whose parts
    are ``thickness`` thick [m].

    Defaults: h = min(3 t_max, R / 6) with t_max the thickest part, and a band of
    max(2 t_max, 2 h) along the cut (the shell kinematics prescribed there disturb the solid
    over about a thickness, spread by the mesh over about an element). Why the thickest part:
    the convergence study of README "Joint sub-model of panel boxes" (the region's largest
    stress within 1.1 % from h = 50 mm to 9 mm at a fixed band). Given values are checked.
    """
    t_max = float(np.max(np.asarray(thickness, float)))
    h = min(3.0 * t_max, radius / 6.0) if mesh_size is None else float(mesh_size)
    if not (np.isfinite(h) and h > 0):
        raise InputError(f"mesh_size={mesh_size!r} must be a positive length in m")
    band = max(2.0 * t_max, 2.0 * h) if band is None else float(band)
    if not (0 <= band < radius):
        raise InputError(f"band={band!r} must be between 0 and the radius {radius:.4g} m")
    grading = float(hole_grading)
    if not (np.isfinite(grading) and grading >= 0):
        raise InputError(f"hole_grading={hole_grading!r} must be a growth rate >= 0 (0: no grading)")
    return h, band, grading


def _cut_equilibrium_error(reactions: np.ndarray, applied: np.ndarray) -> float:
    """|sum of the cut's nodal reactions + the loads inside| / the larger of |reactions| and |loads|."""
    return float(np.linalg.norm(reactions.sum(axis=0) + applied)
                 / max(np.abs(reactions).sum(axis=0).max(), np.linalg.norm(applied), 1e-300))


def _tet_elasticity(structure: Structure, tet_parts: np.ndarray):
    """Lamé parameters, density and material index of every tetrahedron from its part's material."""
    mats = structure.materials
    mat = structure.material[tet_parts]
    E = np.array([m.E for m in mats])[mat]
    nu = np.array([m.nu for m in mats])[mat]
    rho = np.array([m.density for m in mats])[mat]
    return E * nu / ((1 + nu) * (1 - 2 * nu)), E / (2 * (1 + nu)), rho, mat


def _region_system(loads, structure: Structure, src, solid, tm, sb, thick):
    """Stiffness (CSR), nodal loads (N, 3), Lamé parameters and material index of a solid region."""
    from .solid import assemble_elasticity

    lam, mu, rho, mat = _tet_elasticity(structure, src[solid.tet_part])
    K = assemble_elasticity(sb, lam, mu).tocsr()
    return K, _region_loads(loads, structure, src, solid, tm, sb, thick, rho), lam, mu, mat


def _driven_by_shell(K, f, nodes, cuts, radius, global_result, *, tie=None, tied=None):
    """The region solved with its nodes on ``cuts`` moved as the global shell's section there.

    Returns (on_cut mask, displacements, solve diagnostics); InputError when no free node lies
    on the cut (``tied``: nodes tied to masters, which do not count).
    """
    on_cut = segment_distance(nodes.proj, cuts) <= 1e-6 * radius
    if not np.any(on_cut if tied is None else on_cut & ~tied):
        raise InputError("no node of the sub-model lies on its cut; check the radius")
    u_mid, th_mid = shell_field_at(global_result, nodes.proj[on_cut])
    g = u_mid + np.cross(th_mid, nodes.points[on_cut] - nodes.proj[on_cut])
    u, lin = _solve_driven(K, f, on_cut, g, tie=tie)
    return on_cut, u, lin


def _von_mises(s):
    d0, d1, d2 = s[..., 0, 0] - s[..., 1, 1], s[..., 1, 1] - s[..., 2, 2], s[..., 2, 2] - s[..., 0, 0]
    sh = s[..., 0, 1] ** 2 + s[..., 1, 2] ** 2 + s[..., 0, 2] ** 2
    return np.sqrt(0.5 * (d0**2 + d1**2 + d2**2) + 3.0 * sh)


def _region_loads(loads, structure: Structure, src, solid, tm, sb, thick, rho) -> np.ndarray:
    """(n, 3) nodal forces of the loads inside a sub-model region (its pieces' own share)."""
    from skfem import ElementTetP2

    n = sb.N
    f = np.zeros((n, 3))
    if not isinstance(loads, Loads):
        # part tractions (hexfem.fem.loading, e.g. a load combination) as body forces through the thickness
        body = np.asarray(loads.face_traction(structure), float)[src[solid.tet_part]] / thick[solid.tet_part][:, None]
        phi = np.stack([np.asarray(sb.basis[i][0]) for i in range(sb.Nbfun)])
        for c in range(3):
            fe = np.einsum("ieq,eq->ie", phi, sb.dx) * body[None, :, c]
            f[:, c] += np.bincount(sb.element_dofs.ravel(), weights=fe.ravel(), minlength=n)
    elif loads.self_weight:
        phi = np.stack([np.asarray(sb.basis[i][0]) for i in range(sb.Nbfun)])
        fe = np.einsum("ieq,eq->ie", phi, sb.dx) * rho[None, :]
        f += np.bincount(sb.element_dofs.ravel(), weights=fe.ravel(), minlength=n)[:, None] * np.asarray(
            loads.gravity, float)[None, :]
    if isinstance(loads, Loads) and loads.pressure:
        from skfem import FacetBasis, LinearForm

        bf = tm.boundary_facets()
        top = (solid.node_zeta[tm.facets[:, bf]] > 0.5 - 1e-12).all(axis=0)
        top &= structure.kind[src[solid.tet_part[tm.f2t[0, bf]]]] == 0
        if np.any(top):
            fb = FacetBasis(tm, ElementTetP2(), facets=bf[top], intorder=2)
            p = float(loads.pressure)
            for c in range(3):
                f[:, c] += LinearForm(lambda w_, w, c=c: -p * w.n[c] * w_).assemble(fb)
    return f


def segment_distance(points: np.ndarray, segments: np.ndarray) -> np.ndarray:
    """(n,) distance of every point from the nearest of the (s, 2, 3) segments."""
    out = np.full(len(points), np.inf)
    for a, b in np.asarray(segments, float).reshape(-1, 2, 3):
        ab = b - a
        s = np.clip((points - a) @ ab / float(ab @ ab), 0.0, 1.0)
        out = np.minimum(out, np.linalg.norm(points - (a + s[:, None] * ab), axis=1))
    return out


def _solve_driven(K, f: np.ndarray, on_cut: np.ndarray, g: np.ndarray, tie=None):
    """Solve K u = f with u = g prescribed on the cut nodes (and tied nodes following ``tie``).

    ``tie``: optional (P (n, n) csr, tied (n,) bool) of :func:`hexfem.fem.solid.tie_matrix`:
    u = P u~, the tied nodes' own unknowns unused. Returns (u (3n,), LinearSolve).
    """
    import scipy.sparse as sp

    from .solve import solve_spd

    n = len(on_cut)
    T = None
    tied = np.zeros(n, dtype=bool)
    if tie is not None:
        P, tied = tie
        T = sp.kron(P, sp.identity(3), format="csr")
        K = (T.T @ K @ T).tocsr()
        f = T.T @ np.asarray(f, float).ravel()
    drive = on_cut & ~tied
    D = (3 * np.flatnonzero(drive)[:, None] + np.arange(3)).ravel()
    xD = np.asarray(g, float)[drive[on_cut]].ravel()
    free = np.ones(3 * n, dtype=bool)
    free[D] = False
    free[np.repeat(tied, 3)] = False
    rhs = np.asarray(f, float).ravel()[free] - K[free][:, D] @ xD
    lin = solve_spd(K[free][:, free], rhs)
    ut = np.zeros(3 * n)
    ut[free] = lin.x
    ut[D] = xD
    return (T @ ut if T is not None else ut), lin


def _nodal_von_mises(tm, sb, u3: np.ndarray, lam: np.ndarray, mu: np.ndarray):
    """von Mises at every tetrahedron's corners (E, 4) and averaged at the P2 nodes (n,)."""
    from skfem import Basis, ElementTetP2

    corners = np.array([[0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]])
    cb = Basis(tm, ElementTetP2(), quadrature=(corners, np.full(4, 1.0 / 24)))
    grads = np.stack([cb.basis[i][0].grad for i in range(cb.Nbfun)])  # (nb, 3, E, 4)
    ue = u3[cb.element_dofs]  # (nb, E, 3)
    gu = np.einsum("iec,ijeq->eqcj", ue, grads)
    eps = 0.5 * (gu + gu.transpose(0, 1, 3, 2))
    tr = np.einsum("eqii->eq", eps)
    sig = 2 * mu[:, None, None, None] * eps + (lam[:, None] * tr)[:, :, None, None] * np.eye(3)
    vm_c = _von_mises(sig)  # (E, 4)
    nv = tm.p.shape[1]
    acc = np.zeros(nv)
    cnt = np.bincount(tm.t.ravel(), minlength=nv)
    np.add.at(acc, tm.t.T, vm_c)
    vm_vertex = acc / np.maximum(cnt, 1)
    vm_nodes = np.zeros(sb.N)
    vm_nodes[sb.nodal_dofs[0]] = vm_vertex
    if sb.edge_dofs.size:
        ea, eb = tm.edges
        vm_nodes[sb.edge_dofs[0]] = 0.5 * (vm_vertex[ea] + vm_vertex[eb])
    return vm_c, vm_nodes
