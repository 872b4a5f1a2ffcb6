"""The printed joints as built: a rigid body per joint, held by the springs of its fitted screws.

In the screwed model of panel boxes (:func:`hexfem.fem.boxes.panel_boxes`, ``joints="screwed"``)
the walls at a vertex no longer share the nodes of its node axis: each wall's end has its own.
What joins them below the vertex is the printed joint, modelled as

* a **rigid body** (an assumption: the 5 mm PETG cup is much stiffer in its own plane than the
  screws' slip, and its own deformation is not modelled) of six degrees of freedom about a
  reference point (the middle of the node axis, where the joint's mass was spread before),
  carrying the joint's weight;
* held by **one spring per fitted screw** (``Joints.fitted``) at the screw's pilot hole in its
  ply (a point of the modelled wall plane, found in the element that contains it: the ply side
  is interpolated by the element's shape functions, so the spring does not move with the mesh).
  The spring is ``k_lat (I - a a^T) + k_ax a a^T`` (a the screw's axis):

  - lateral: the slip modulus of EN 1995-1-1 Table 7.1 for screws in pre-drilled holes,
    K_ser = rho_m^1.5 d / 23 N/mm (rho_m in kg/m3, d in mm), with rho_m the plywood's mean
    density, and at the ultimate limit state K_u = 2/3 K_ser (2.3.2.2(2)); the code's value
    is timber-to-timber: for a PETG cup on plywood it is an **assumption** (a printed polymer
    is softer in bearing than timber), scaled by ``slip_factor`` (default 1) to show how the
    results depend on it;
  - axial (withdrawal): EN 1995-1-1 gives no slip modulus; **assumption**: equal to the lateral
    one (``axial_ratio`` 1).

The joint bodies are condensed out of the shell's stiffness (each body's six DOFs are
eliminated per joint, so the model keeps its 6 DOFs per node and everything downstream, the
load set, buckling and the accuracy sequence, sees one symmetric stiffness): a joint held by
fewer than three non-collinear screws is a mechanism and is refused, naming it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from ..errors import InputError

__all__ = ["ScrewedJoints", "ScrewSprings", "slip_modulus", "fitted_screws", "SLIP_SOURCE", "MECHANISM_RATIO"]

#: The joint body's stiffness (translations per unit force, rotations per unit moment over the screws'
#: spread squared) has its smallest eigenvalue below this share of its largest: a mechanism.
MECHANISM_RATIO = 1e-6

SLIP_SOURCE = ("lateral: EN 1995-1-1 Table 7.1, screws in pre-drilled holes, K_ser = rho_m^1.5 d / 23 N/mm "
               "(rho_m the plywood's mean density), ULS K_u = 2/3 K_ser (2.3.2.2(2)); timber-to-timber in the code, "
               "an assumption for a printed PETG cup on plywood (scaled by slip_factor); axial (withdrawal): no code "
               "value, assumed equal to the lateral one times axial_ratio")


def slip_modulus(rho_m: float, d: float) -> float:
    """K_ser in N/m of one screw in a pre-drilled hole, EN 1995-1-1 Table 7.1 (rho_m kg/m3, d m)."""
    return float(rho_m) ** 1.5 * (float(d) * 1e3) / 23.0 * 1e3


def fitted_screws(fab) -> dict:
    """Every fitted screw of the fabrication's joints, the box and ply it holds and where.

    Returns a dict of arrays over the screws: 'joint' (index into ``fab.parts.joints``),
    'vertex', 'box' (the net face whose ply the screw enters), 'edge' (that ply's net edge),
    'aperture' (its centre on the cup), 'axis' (unit, from the cup into the ply), 'pilot' (the
    pilot hole's centre, on the wall plane), 'side' (the cup's lateral face it passes through),
    'diameter'; and 'unjoined' (screws whose axis meets no pilot of the joint's walls).
    """
    joints = fab.parts.joints
    jh = joints.bores
    plies = fab.parts.plies
    ph = plies.holes
    pil = np.flatnonzero(ph.kind == "pilot")
    pilot_ply, pilot_centre = np.asarray(ph.part[pil]), np.asarray(ph.center[pil], float)
    ply_edge, ply_box = np.asarray(plies.edge), np.asarray(plies.face)
    out = {k: [] for k in ("joint", "vertex", "box", "edge", "aperture", "axis", "pilot", "side", "diameter")}
    unjoined = int((~joints.fitted_mask).sum())
    for jj, v in enumerate(np.asarray(joints.vertex)):
        sel = np.flatnonzero((jh.kind == "screw") & (jh.part == jj))
        if sel.size == 0:
            continue
        pts = np.asarray(jh.center[sel], float)
        axes = np.asarray(jh.axis[sel], float)
        _, face_of = joints.lateral_faces(jj, pts)
        k = int(joints.sides[jj])
        real = [int(e) for e in joints.edge_of_side[jj, :k] if e >= 0]
        radii = 0.5 * np.asarray(jh.diameter[sel], float)
        ply, pidx = _pilot_ply(pts, axes, radii, np.flatnonzero(np.isin(ply_edge, real)), pilot_ply, pilot_centre)
        unjoined += int((ply < 0).sum())
        for i in np.flatnonzero(ply >= 0):
            out["joint"].append(jj)
            out["vertex"].append(int(v))
            out["box"].append(int(ply_box[ply[i]]))
            out["edge"].append(int(ply_edge[ply[i]]))
            out["aperture"].append(pts[i])
            out["axis"].append(axes[i] / np.linalg.norm(axes[i]))
            out["pilot"].append(pilot_centre[pidx[i]])
            out["side"].append(int(face_of[i]))
            out["diameter"].append(float(jh.diameter[sel][i]))
    res = {k: np.asarray(v, dtype=np.int64 if k in ("joint", "vertex", "box", "edge", "side") else float)
           for k, v in out.items()}
    for k in ("aperture", "axis", "pilot"):
        res[k] = res[k].reshape(-1, 3)
    res["unjoined"] = unjoined
    return res


def _pilot_ply(centres, axes, radii, plies, pilot_ply, pilot_centre) -> tuple[np.ndarray, np.ndarray]:
    """Per screw (centre, axis, radius): the ply among ``plies`` whose pilot hole lies on its axis
    (closer to it than the screw's radius, ahead of it; the nearest such) and that pilot's index
    into ``pilot_ply``; -1 for none."""
    on = np.flatnonzero(np.isin(pilot_ply, plies))
    if on.size == 0:
        return -np.ones(len(centres), np.int64), -np.ones(len(centres), np.int64)
    rel = pilot_centre[on][None, :, :] - centres[:, None, :]  # (S, P, 3)
    along = np.einsum("spj,sj->sp", rel, axes)
    off = np.linalg.norm(rel - along[..., None] * axes[:, None, :], axis=-1)
    hit = (off < radii[:, None]) & (along > 0)
    best = np.argmin(np.where(hit, along, np.inf), axis=1)
    found = hit.any(axis=1)
    return np.where(found, pilot_ply[on][best], -1), np.where(found, on[best], -1)


def _skew(r: np.ndarray) -> np.ndarray:
    """(n, 3, 3) the cross-product matrices [r]x of (n, 3) vectors."""
    z = np.zeros(len(r))
    return np.stack([np.stack([z, -r[:, 2], r[:, 1]], 1), np.stack([r[:, 2], z, -r[:, 0]], 1),
                     np.stack([-r[:, 1], r[:, 0], z], 1)], 1)


@dataclass(frozen=True, eq=False)
class ScrewedJoints:
    """The joint bodies of a screwed panel-box model and their screws (module docstring).

    Attributes
    ----------
    vertex : (J,) int
        The net vertex of every joint body.
    centre : (J, 3)
        Its reference point (the middle of its node axis) in m: the rigid body's DOFs and its weight act there.
    mass_kg : (J,)
    joint, box, edge : (S,) int
        Per screw: its joint body (row of ``vertex``), the box (net face) and the ply's net edge it holds.
    point : (S, 3)
        The pilot hole's centre on the modelled wall plane (m): where the spring acts.
    axis : (S, 3)
        Unit screw direction.
    faces : (S, 2) int
        The structure faces the point may lie in (the wall of its edge; a twisted wall's two triangles), -1 padding.
    k_lateral, k_axial : float
        Spring stiffnesses in N/m.
    diagnostics : dict
        'slip' (the values and their source), 'screws_per_joint' (min, max).
    """

    vertex: np.ndarray
    centre: np.ndarray
    mass_kg: np.ndarray
    joint: np.ndarray
    box: np.ndarray
    edge: np.ndarray
    point: np.ndarray
    axis: np.ndarray
    faces: np.ndarray
    k_lateral: float
    k_axial: float
    diagnostics: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not (np.isfinite(self.k_lateral) and self.k_lateral > 0 and np.isfinite(self.k_axial) and self.k_axial > 0):
            raise InputError(f"screw spring stiffnesses must be positive, got lateral {self.k_lateral!r} N/m, "
                             f"axial {self.k_axial!r} N/m")
        # a joint body held by fewer than three non-collinear screws (or none) is a mechanism
        counts = np.bincount(self.joint, minlength=len(self.vertex))
        for j in range(len(self.vertex)):
            ratio = self._stiffness_ratio(j) if counts[j] else 0.0
            if ratio < MECHANISM_RATIO:
                raise InputError(
                    f"the joint at vertex {int(self.vertex[j])} is held by {int(counts[j])} fitted screw(s)"
                    + (" on one line" if counts[j] >= 2 else "")
                    + ": a mechanism in the screwed joint model (it needs three screws not on one line); "
                    "fit more screws there or analyse with joints = 'rigid'")

    @property
    def n_joints(self) -> int:
        return int(len(self.vertex))

    @property
    def n_screws(self) -> int:
        return int(len(self.joint))

    def spring_matrices(self) -> np.ndarray:
        """(S, 3, 3) every screw's spring in global axes, N/m."""
        a = self.axis
        aa = np.einsum("si,sj->sij", a, a)
        return self.k_lateral * (np.eye(3) - aa) + self.k_axial * aa

    def body_maps(self) -> np.ndarray:
        """(S, 3, 6) B: the displacement of every screw point of the rigid body from its six DOFs
        (translation, rotation about its centre): u = U + theta x r."""
        r = self.point - self.centre[self.joint]
        return np.concatenate([np.broadcast_to(np.eye(3), (len(r), 3, 3)), -_skew(r)], axis=2)

    def body_stiffness(self) -> np.ndarray:
        """(J, 6, 6) every body's stiffness on its springs, sum B^T k B."""
        B, k = self.body_maps(), self.spring_matrices()
        out = np.zeros((self.n_joints, 6, 6))
        np.add.at(out, self.joint, np.einsum("sai,sab,sbj->sij", B, k, B))
        return out

    def _stiffness_ratio(self, j: int) -> float:
        sel = self.joint == j
        r = self.point[sel] - self.centre[j]
        L = float(np.sqrt(np.mean(np.sum(r**2, axis=1)))) or 1.0
        B = np.concatenate([np.broadcast_to(np.eye(3), (len(r), 3, 3)), -_skew(r) / L], axis=2)
        a = self.axis[sel]
        aa = np.einsum("si,sj->sij", a, a)
        k = (np.eye(3) - aa) + (self.k_axial / self.k_lateral) * aa
        K = np.einsum("sai,sab,sbj->ij", B, k, B)
        lam = np.linalg.eigvalsh(K)
        return float(lam[0] / lam[-1]) if lam[-1] > 0 else 0.0

    def summary(self) -> dict:
        counts = np.bincount(self.joint, minlength=self.n_joints)
        return {"model": "screwed", "joint_bodies": self.n_joints, "screws": self.n_screws,
                "screws_per_joint_min": int(counts.min()) if counts.size else 0,
                "screws_per_joint_max": int(counts.max()) if counts.size else 0,
                "k_lateral_n_m": float(self.k_lateral), "k_axial_n_m": float(self.k_axial), **self.diagnostics}

    def springs(self, surface, frames: np.ndarray) -> "ScrewSprings":
        """The springs on a surface mesh (each screw point in the element containing it)."""
        return ScrewSprings(self, surface, frames)


class ScrewSprings:
    """The screwed joints on one surface mesh: the condensed stiffness, the bodies' weights as nodal
    forces, and the springs' forces of a solution."""

    def __init__(self, joints: ScrewedJoints, surface, frames: np.ndarray):
        self.joints = joints
        P = surface.n_nodes
        self.n_nodes = P
        self.nodes, self.shape, self.outside_m = _locate(joints, surface, frames)
        self.B = joints.body_maps()
        self.k = joints.spring_matrices()
        Kjj = joints.body_stiffness()
        self.Kinv = np.linalg.inv(Kjj)
        # G_s = (N_s x I3)^T k_s B_s: (S, 4, 3, 6); condensed K = K_ss - G Kinv G^T per joint
        kB = np.einsum("sab,sbj->saj", self.k, self.B)
        self.G = self.shape[:, :, None, None] * kB[:, None, :, :]
        rows, cols, vals = [], [], []
        dof = (6 * self.nodes[:, :, None] + np.arange(3)).reshape(len(self.nodes), 12)  # (S, 12)
        self.dof = dof
        Nk = np.einsum("sm,sn,sab->smanb", self.shape, self.shape, self.k).reshape(-1, 12, 12)
        rows.append(np.repeat(dof, 12, axis=1).ravel())
        cols.append(np.tile(dof, (1, 12)).ravel())
        vals.append(Nk.ravel())
        order = np.argsort(joints.joint, kind="stable")
        starts = np.searchsorted(joints.joint[order], np.arange(joints.n_joints + 1))
        self._by_joint = [order[starts[j]: starts[j + 1]] for j in range(joints.n_joints)]
        for j, sel in enumerate(self._by_joint):
            Gj = self.G[sel].reshape(-1, 6)  # (12 n, 6)
            d = dof[sel].ravel()
            C = -Gj @ self.Kinv[j] @ Gj.T
            rows.append(np.repeat(d, d.size))
            cols.append(np.tile(d, d.size))
            vals.append(C.ravel())
        self.K = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                               shape=(6 * P, 6 * P))
        self.K = (0.5 * (self.K + self.K.T)).tocsr()

    def body_loads(self, gravity) -> np.ndarray:
        """(J, 6) every body's weight: force and moment about its centre (zero)."""
        f = np.zeros((self.joints.n_joints, 6))
        f[:, :3] = self.joints.mass_kg[:, None] * np.asarray(gravity, float)[None, :]
        return f

    def nodal_loads(self, gravity) -> np.ndarray:
        """(P, 3) the bodies' weights condensed onto the shell nodes (G Kinv f_j; they sum to the weights)."""
        fj = self.body_loads(gravity)
        q = np.einsum("jab,jb->ja", self.Kinv, fj)  # the bodies' motion on fixed plies
        fs = np.einsum("smaj,sj->sma", self.G, q[self.joints.joint])  # (S, 4, 3)
        out = np.zeros((self.n_nodes, 3))
        np.add.at(out, self.nodes.ravel(), fs.reshape(-1, 3))
        return out

    def body_displacement(self, u: np.ndarray, gravity) -> np.ndarray:
        """(J, 6) every body's translation and rotation (about its centre) of a shell solution u (6 P,)."""
        u = np.asarray(u, float).ravel()
        Gu = np.einsum("smaj,sma->sj", self.G, u[self.dof].reshape(-1, 4, 3))
        rhs = self.body_loads(gravity)
        np.add.at(rhs, self.joints.joint, Gu)
        return np.einsum("jab,jb->ja", self.Kinv, rhs)

    def screw_forces(self, u: np.ndarray, gravity) -> np.ndarray:
        """(S, 3) the force every screw's spring exerts on its ply (from the joint) in N, global axes."""
        u = np.asarray(u, float).ravel()
        q = self.body_displacement(u, gravity)
        ply = np.einsum("sm,sma->sa", self.shape, u[self.dof].reshape(-1, 4, 3))
        body = np.einsum("saj,sj->sa", self.B, q[self.joints.joint])
        return np.einsum("sab,sb->sa", self.k, body - ply)

    def nodal_spring_forces(self, u: np.ndarray, gravity) -> tuple[np.ndarray, np.ndarray]:
        """The screw forces on the ply as nodal forces: (S, 4) node ids and (S, 4, 3) N."""
        F = self.screw_forces(u, gravity)
        return self.nodes, self.shape[:, :, None] * F[:, None, :]


def _locate(joints: ScrewedJoints, surface, frames: np.ndarray, *, near: int = 24, iterations: int = 12):
    """Per screw: the 4 nodes of the quad holding its point, the bilinear shape functions there,
    and how far outside its wall the point lies (0 inside; m).

    Candidates are the ``near`` elements whose centres are nearest (of the screw's wall faces);
    a screw none of whose candidates holds it is looked up among all of its wall's elements (a
    point beyond its wall: the nearest point of the wall's elements).
    """
    from scipy.spatial import cKDTree

    conn = np.asarray(surface.elements)
    part = np.asarray(surface.part)
    X = np.asarray(surface.nodes, float)
    S = joints.n_screws
    centres = X[conn].mean(axis=1)
    k = min(near, len(conn))
    cand = cKDTree(centres).query(joints.point, k=k)[1].reshape(S, k)
    ok = (part[cand] == joints.faces[:, :1]) | (part[cand] == joints.faces[:, 1:])
    xi = _inverse_bilinear(X, conn, part, frames, cand, joints.point, iterations)
    err = np.where(ok, np.max(np.abs(xi), axis=2) - 1.0, np.inf)
    best = np.argmin(err, axis=1)
    el = cand[np.arange(S), best]
    q = xi[np.arange(S), best]
    # no candidate on its wall, or none holding the point: all of the wall's elements
    for s in np.flatnonzero(~ok.any(axis=1) | (err[np.arange(S), best] > 1e-9)):
        mine = np.flatnonzero(np.isin(part, joints.faces[s][joints.faces[s] >= 0]))
        if mine.size == 0:
            raise InputError(f"screw {s} of the joint at vertex {int(joints.vertex[joints.joint[s]])}: its wall "
                             "has no elements")
        x1 = _inverse_bilinear(X, conn, part, frames, mine[None, :], joints.point[s:s + 1], iterations)[0]
        # the element holding the point, else (a pilot beyond its modelled wall) the nearest one
        e1 = np.max(np.abs(x1), axis=1) - 1.0
        if e1.min() > 1e-9:
            ends = np.einsum("cm,cmi->ci", _bilinear(np.clip(x1, -1.0, 1.0)), X[conn[mine]])
            e1 = np.linalg.norm(ends - joints.point[s], axis=1)
        b = int(np.argmin(e1))
        el[s], q[s] = mine[b], x1[b]
    q = np.clip(q, -1.0, 1.0)
    shape = _bilinear(q)
    nodes = conn[el]
    outside = np.linalg.norm(np.einsum("sm,smi->si", shape, X[nodes]) - joints.point, axis=1)
    return nodes, shape, outside


_XI = np.array([-1.0, 1.0, 1.0, -1.0])
_ETA = np.array([-1.0, -1.0, 1.0, 1.0])


def _bilinear(q: np.ndarray) -> np.ndarray:
    """(..., 4) bilinear shape functions at natural coordinates q (..., 2)."""
    return 0.25 * (1 + _XI * q[..., :1]) * (1 + _ETA * q[..., 1:])


def _inverse_bilinear(X, conn, part, frames, cand, points, iterations) -> np.ndarray:
    """(S, c, 2) natural coordinates of every point in each of its candidate quads (Newton, in the part's plane)."""
    R = frames[part[cand]]  # (S, c, 3, 3)
    x0 = X[conn[cand][..., 0]]  # (S, c, 3)
    xe = np.einsum("scij,sckj->scki", R, X[conn[cand]] - x0[:, :, None, :])[..., :2]  # (S, c, 4, 2)
    p = np.einsum("scij,scj->sci", R, points[:, None, :] - x0)[..., :2]
    xi = np.zeros(p.shape)
    for _ in range(iterations):
        N = _bilinear(xi)
        dN = np.stack([0.25 * _XI * (1 + _ETA * xi[..., 1:]), 0.25 * _ETA * (1 + _XI * xi[..., :1])], axis=-1)
        r = np.einsum("scm,scmi->sci", N, xe) - p
        J = np.einsum("scmk,scmi->scik", dN, xe)
        xi = np.clip(xi - np.linalg.solve(J, r[..., None])[..., 0], -3.0, 3.0)
    return xi
