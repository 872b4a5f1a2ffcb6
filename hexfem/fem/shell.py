"""Flat-shell model: MITC4 Reissner-Mindlin bending + QM6 membrane + drilling, in 6-DOF nodes.

Every planar part (a face of the structure's PolyMesh) is meshed into quadrilaterals lying in
its plane. Each element is formed in the part's own 2-D frame (e1, e2 in the plane, e3 the
part normal) and rotated to global nodes with six degrees of freedom
(ux, uy, uz, rx, ry, rz), so parts meeting at an angle along a shared edge form a folded plate.

Element (all matrices formed for every element at once with numpy, 2 x 2 Gauss points):

- bending: Reissner-Mindlin with bilinear w and rotations; transverse shear by the MITC4
  assumed covariant strains tied at the edge midpoints (Bathe & Dvorkin 1985), which removes
  shear locking for thin plates;
- membrane: bilinear displacements with the QM6 incompatible modes (Wilson et al. 1973,
  Taylor et al. 1976 correction for the patch test), condensed statically; exact in-plane
  bending of rectangles;
- drilling: the Hughes-Brezzi penalty gamma * t * int (theta_z - omega)^2 dA with
  omega = (dv/dx - du/dy) / 2 and gamma = ``drilling`` * G, which ties the drilling rotation
  to the in-plane rotation and removes the singular rz at coplanar nodes.

Rotations act as vectors: a point at distance z above the mid-surface moves by
theta x (0, 0, z), so u = z ry, v = -z rx in the part frame. "Top" is the side the part
normal points to (z = +t/2).
"""

from __future__ import annotations

import logging
import time

import numpy as np
import scipy.sparse as sp

from ..errors import GeometryWarning, InputError
from .meshing import SurfaceMesh, mesh_parts, part_frames, point_load_nodes
from .lumped import line_mass_forces, line_mass_gravity, line_mass_weights
from .recovery import patch_recovery
from .problem import Loads, Structure, Support
from .results import FemResult
from .solve import check_rigid_modes, rigid_body_modes, solve_spd
from ..validation import caller_stacklevel

__all__ = ["solve_shell", "mitc4_stiffness", "ShellOperator", "shell_operator", "support_mask"]

log = logging.getLogger("hexfem")

_G = 1.0 / np.sqrt(3.0)
#: Corner natural coordinates of the 4-node quad (counter-clockwise).
_XI = np.array([-1.0, 1.0, 1.0, -1.0])
_ETA = np.array([-1.0, -1.0, 1.0, 1.0])
#: 2 x 2 Gauss points in the same order as the corners (unit weights).
_GP = np.column_stack([_XI * _G, _ETA * _G])

# positions of the sub-matrices in the 24 local DOFs (node a: 6a + [u, v, w, rx, ry, rz])
_MEM = (6 * np.arange(4)[:, None] + np.array([0, 1])).ravel()
_BEND = (6 * np.arange(4)[:, None] + np.array([2, 3, 4])).ravel()

_CHUNK = 8192  # elements per vectorised block (bounds temporary memory)
#: Largest membrane-stiffness contrast E t between elements for congruent elements to share
#: one matrix (their corners agree to 1e-9 of their size: 1e-6 of the softest part at most).
SHARED_CONTRAST = 1e3
_KEEP_BYTES = 512 * 2**20  # keep the element matrices for residuals below this size


def _shape(xi, eta):
    """Bilinear shape functions (4,) and natural derivatives (2, 4) at one point."""
    n = 0.25 * (1 + _XI * xi) * (1 + _ETA * eta)
    d = np.stack([0.25 * _XI * (1 + _ETA * eta), 0.25 * _ETA * (1 + _XI * xi)])
    return n, d


def _plane_stress(E, nu):
    """(T, 3, 3) plane-stress elasticity matrices."""
    c = (E / (1 - nu**2))[:, None, None] * np.array([[1, 0, 0], [0, 1, 0], [0, 0, 0]], float)
    c = c + (E * nu / (1 - nu**2))[:, None, None] * np.array([[0, 1, 0], [1, 0, 0], [0, 0, 0]], float)
    c = c + (E / (2 * (1 + nu)))[:, None, None] * np.array([[0, 0, 0], [0, 0, 0], [0, 0, 1]], float)
    return c


def _jacobian(xl, dnat):
    """J (T, 2, 2) rows (d/dxi, d/deta) of (x, y), its determinant and inverse."""
    J = np.einsum("ak,tkb->tab", dnat, xl)
    det = J[:, 0, 0] * J[:, 1, 1] - J[:, 0, 1] * J[:, 1, 0]
    inv = np.stack(
        [np.stack([J[:, 1, 1], -J[:, 0, 1]], -1), np.stack([-J[:, 1, 0], J[:, 0, 0]], -1)], 1
    ) / det[:, None, None]
    return J, det, inv


def _membrane_b(dxy):
    """(T, 3, 8) membrane strain operator from Cartesian derivatives (T, 2, 4)."""
    t = dxy.shape[0]
    B = np.zeros((t, 3, 8))
    B[:, 0, 0::2] = dxy[:, 0]
    B[:, 1, 1::2] = dxy[:, 1]
    B[:, 2, 0::2] = dxy[:, 1]
    B[:, 2, 1::2] = dxy[:, 0]
    return B


def _incompatible_b(xi, eta, inv0, det0, det):
    """(T, 3, 4) strain operator of the QM6 modes (1 - xi^2, 1 - eta^2) for u and v."""
    dnat = np.array([[-2 * xi, 0.0], [0.0, -2 * eta]])  # columns: P1, P2
    d = np.einsum("tab,bp->tap", inv0, dnat) * (det0 / det)[:, None, None]  # (T, 2, 2)
    t = d.shape[0]
    G = np.zeros((t, 3, 4))
    G[:, 0, 0:2] = d[:, 0]
    G[:, 2, 0:2] = d[:, 1]
    G[:, 1, 2:4] = d[:, 1]
    G[:, 2, 2:4] = d[:, 0]
    return G


def _bending_b(dxy):
    """(T, 3, 12) curvature operator; node a has columns (w, rx, ry) = 3a + (0, 1, 2)."""
    t = dxy.shape[0]
    B = np.zeros((t, 3, 12))
    B[:, 0, 2::3] = dxy[:, 0]  # k_xx = d(ry)/dx
    B[:, 1, 1::3] = -dxy[:, 1]  # k_yy = -d(rx)/dy
    B[:, 2, 1::3] = -dxy[:, 0]  # k_xy = d(ry)/dy - d(rx)/dx
    B[:, 2, 2::3] = dxy[:, 1]
    return B


def _covariant_shear(xl, xi, eta):
    """(T, 2, 12) covariant transverse shear (e_xi, e_eta) at one point, from the DOFs."""
    n, dnat = _shape(xi, eta)
    J = np.einsum("ak,tkb->tab", dnat, xl)
    t = xl.shape[0]
    B = np.zeros((t, 2, 12))
    for r in range(2):  # r = 0: xi, 1: eta
        B[:, r, 0::3] = dnat[r]
        B[:, r, 1::3] = -n[None, :] * J[:, r, 1, None]  # -N_a y_,r rx
        B[:, r, 2::3] = n[None, :] * J[:, r, 0, None]  # +N_a x_,r ry
    return B


def _mitc4_tying(xl):
    """Covariant shear rows at the MITC4 tying points A (0,-1), C (0,1) of e_xi and
    D (-1,0), B (1,0) of e_eta: four (T, 12) arrays."""
    return (
        _covariant_shear(xl, 0.0, -1.0)[:, 0],
        _covariant_shear(xl, 0.0, 1.0)[:, 0],
        _covariant_shear(xl, -1.0, 0.0)[:, 1],
        _covariant_shear(xl, 1.0, 0.0)[:, 1],
    )


def _mitc4_shear_b(tying, xi, eta, inv):
    """(T, 2, 12) MITC4 assumed Cartesian shear strains (gamma_xz, gamma_yz) at a point."""
    bA, bC, bD, bB = tying
    e = np.stack([0.5 * (1 - eta) * bA + 0.5 * (1 + eta) * bC, 0.5 * (1 - xi) * bD + 0.5 * (1 + xi) * bB], 1)
    return inv @ e


def _btdb(B, D, w):
    """B^T D B w for stacks: B (T, r, k), D (T, r, r) or None (identity), w (T,)."""
    DB = B if D is None else D @ B
    return np.swapaxes(B, 1, 2) @ (DB * w[:, None, None])


def _drill_b(n, dxy):
    """(T, 1, 12) operator of omega - theta_z; node a has columns (u, v, rz)."""
    t = dxy.shape[0]
    B = np.zeros((t, 1, 12))
    B[:, 0, 0::3] = -0.5 * dxy[:, 1]
    B[:, 0, 1::3] = 0.5 * dxy[:, 0]
    B[:, 0, 2::3] = -n[None, :]
    return B


def mitc4_stiffness(xl, *, E, nu, thickness, shear_factor=5.0 / 6.0, drilling=1e-2):
    """Local stiffness of flat MITC4/QM6 shell quads.

    Parameters
    ----------
    xl : (T, 4, 2)
        Corner coordinates in the element plane, counter-clockwise.
    E, nu, thickness : (T,) or float
    shear_factor : float
        Transverse shear correction factor (5/6).
    drilling : float
        Drilling penalty as a fraction of the shear modulus.

    Returns
    -------
    K : (T, 24, 24)
        Local DOFs 6a + (u, v, w, rx, ry, rz).
    recover : dict
        What stress recovery needs: 'alpha' (T, 4, 8) maps membrane DOFs to incompatible
        mode amplitudes, 'area' (T,), 'nint' (T, 4) = int N_a dA.
    """
    xl = np.asarray(xl, dtype=float)
    t_el = xl.shape[0]
    E = np.broadcast_to(np.asarray(E, float), (t_el,))
    nu = np.broadcast_to(np.asarray(nu, float), (t_el,))
    h = np.broadcast_to(np.asarray(thickness, float), (t_el,))
    C = _plane_stress(E, nu)
    Gs = E / (2 * (1 + nu))
    _, d0 = _shape(0.0, 0.0)
    _, det0, inv0 = _jacobian(xl, d0)
    if np.any(det0 <= 0):
        bad = int(np.argmax(det0 <= 0))
        raise InputError(f"shell element {bad} is degenerate or inverted (Jacobian {det0[bad]:.3g})")
    # one product per Gauss point and field: membrane with its incompatible modes (12 columns:
    # 8 nodal + 4 modes, D = C), bending with MITC4 shear (5 strains: curvatures with C h^3 / 12,
    # shear with kappa G h), drilling as an outer product (one strain)
    Kmem = np.zeros((t_el, 12, 12))
    Kb = np.zeros((t_el, 12, 12))
    Kd = np.zeros((t_el, 12, 12))
    nint = np.zeros((t_el, 4))
    Dbs = np.zeros((t_el, 5, 5))
    Dbs[:, :3, :3] = C * (h**3 / 12.0)[:, None, None]
    Dbs[:, 3, 3] = Dbs[:, 4, 4] = h * shear_factor * Gs
    Bmem = np.empty((t_el, 3, 12))
    Bbs = np.empty((t_el, 5, 12))
    tying = _mitc4_tying(xl)
    for xi, eta in _GP:
        n, dnat = _shape(xi, eta)
        _, det, inv = _jacobian(xl, dnat)
        if np.any(det <= 0):
            bad = int(np.argmax(det <= 0))
            raise InputError(f"shell element {bad} is too distorted (Jacobian {det[bad]:.3g} at a Gauss point)")
        dxy = inv @ dnat
        Bmem[:, :, :8] = _membrane_b(dxy)
        Bmem[:, :, 8:] = _incompatible_b(xi, eta, inv0, det0, det)
        Kmem += _btdb(Bmem, C, det * h)
        Bbs[:, :3] = _bending_b(dxy)
        Bbs[:, 3:] = _mitc4_shear_b(tying, xi, eta, inv)
        Kb += _btdb(Bbs, Dbs, det)
        bd = _drill_b(n, dxy)[:, 0] * np.sqrt(det * h * drilling * Gs)[:, None]
        Kd += bd[:, :, None] * bd[:, None, :]
        nint += n[None, :] * det[:, None]
    Kmm, Kma, Kaa = Kmem[:, :8, :8], Kmem[:, :8, 8:], Kmem[:, 8:, 8:]
    alpha = -np.linalg.solve(Kaa, np.swapaxes(Kma, 1, 2))  # (T, 4, 8)
    Km = Kmm + Kma @ alpha
    K = np.zeros((t_el, 4, 6, 4, 6))  # (element, node a, dof i, node b, dof j)
    K[:, :, 0:2, :, 0:2] = Km.reshape(t_el, 4, 2, 4, 2)
    K[:, :, 2:5, :, 2:5] = Kb.reshape(t_el, 4, 3, 4, 3)
    Kd = Kd.reshape(t_el, 4, 3, 4, 3)  # (u, v, rz) per node
    K[:, :, 0:2, :, 0:2] += Kd[:, :, 0:2, :, 0:2]
    K[:, :, 0:2, :, 5] = Kd[:, :, 0:2, :, 2]
    K[:, :, 5, :, 0:2] = Kd[:, :, 2, :, 0:2]
    K[:, :, 5, :, 5] = Kd[:, :, 2, :, 2]
    K = K.reshape(t_el, 24, 24)
    return K, {"alpha": alpha, "nint": nint, "area": nint.sum(1)}


def _shape_integrals(xl):
    """(T, 4) int N_a dA of every element (2 x 2 Gauss points): its consistent area shares."""
    nint = np.zeros(xl.shape[:2])
    for xi, eta in _GP:
        n, dnat = _shape(xi, eta)
        nint += n[None, :] * _jacobian(xl, dnat)[1][:, None]
    return nint


def _rotate(K, R):
    """T^T K T with T = diag(R, ..., R) (8 blocks of 3 DOFs): K (T, 24, 24), R (T, 3, 3).

    As two products with the 3 x 3 frame on the node blocks (K T on the rows' 8 x 3 column
    blocks, then R^T on the 8 row blocks) instead of two 24 x 24 products: 8 x fewer flops.
    """
    t = K.shape[0]
    A = (K.reshape(t, 192, 3) @ R).reshape(t, 8, 3, 24)
    return (np.swapaxes(R, 1, 2)[:, None] @ A).reshape(t, 24, 24)


class ShellOperator:
    """The assembled flat-shell model of a surface mesh (stiffness, loads, stress recovery).

    Build with :func:`shell_operator`.
    """

    def __init__(self, surface, structure, *, shear_factor, drilling):
        self.surface = surface
        self.structure = structure
        conn = np.asarray(surface.elements)
        if surface.cell_type != "quad":
            raise InputError(f"the shell model needs a quad mesh, got {surface.cell_type!r}")
        frames = part_frames(structure.mesh)
        part = np.asarray(surface.part)
        self.R = frames[part]  # (T, 3, 3)
        X = surface.nodes[conn]  # (T, 4, 3)
        loc = np.einsum("tij,tkj->tki", self.R, X - X[:, :1])
        lo, hi = structure.mesh.bounding_box
        size = float(np.max(hi - lo)) or 1.0
        off = float(np.max(np.abs(loc[..., 2]))) if len(loc) else 0.0
        if off > 1e-6 * size:
            import warnings

            warnings.warn(
                f"shell elements are warped by up to {off:.3g} m out of their part plane; the "
                "flat-shell model assumes planar parts (planarize the mesh first)",
                GeometryWarning,
                stacklevel=caller_stacklevel(),
            )
        self.xl = loc[..., :2]
        mats = structure.materials
        mid = structure.material[part]
        self.E = np.array([m.E for m in mats])[mid]
        self.nu = np.array([m.nu for m in mats])[mid]
        self.rho = np.array([m.density for m in mats])[mid]
        self.strength = np.array([m.strength for m in mats])[mid]
        self.t = structure.thickness[part]
        self.part = part
        self.conn = conn
        self.n_nodes = surface.n_nodes
        self.shear_factor = shear_factor
        self.drilling = drilling
        self._line_weights = None  # nodes and shares of the structure's line masses, found once
        t0 = time.perf_counter()
        self.K, self.alpha, self.nint = self._assemble()
        # the screwed joints' springs (their bodies condensed out): added to K, and to K u in internal_force
        self.springs = None if structure.joint_bodies is None else structure.joint_bodies.springs(surface, frames)
        if self.springs is not None:
            self.K = (self.K + self.springs.K).tocsr()
        self.assemble_time = time.perf_counter() - t0

    @property
    def ndof(self) -> int:
        return 6 * self.n_nodes

    @property
    def element_matrices_formed(self) -> int:
        """How many element matrices the assembly formed (fewer than the elements when
        congruent elements shared theirs)."""
        return len(self._distinct_K) if self._distinct_K is not None else len(self.conn)

    def _assemble(self):
        """Element matrices in chunks, summed into 6 x 6 node blocks (BSR), then CSR.

        Congruent elements (the same corner coordinates relative to their first corner in the
        same part's frame, to 1e-9 of their size, and the same material and thickness) share
        one stiffness matrix (unless E t varies by more than SHARED_CONTRAST): when at most half of the elements are distinct (the rows of a
        structured patch), only the distinct ones are formed and the sum runs over them with
        their multiplicities. The load integrals stay every element's own (exact totals).
        """
        T = len(self.conn)
        P = self.n_nodes
        # node-pair keys of the 16 blocks of every element, summed by sorting
        key = (np.repeat(self.conn, 4, axis=1) * P + np.tile(self.conn, (1, 4))).ravel()
        uk, inv = np.unique(key, return_inverse=True)
        rep, which = self._distinct()
        self._Ke = self._distinct_K = self._which = None
        if rep is not None:
            U = len(rep)
            Ku = np.empty((U, 24, 24))
            alpha_u = np.empty((U, 4, 8))
            for s in range(0, U, _CHUNK):
                idx = rep[s : s + _CHUNK]
                Ku[s : s + len(idx)], rec = self._element_matrices(idx)
                alpha_u[s : s + len(idx)] = rec["alpha"]
            self._distinct_K, self._which = Ku, which
            alpha, nint = alpha_u[which], _shape_integrals(self.xl)
            cols = (which[:, None] * 16 + np.arange(16)).ravel()
            S = sp.csr_matrix((np.ones(T * 16), (inv.ravel(), cols)), shape=(len(uk), U * 16))
            blocks = Ku.reshape(U, 4, 6, 4, 6).transpose(0, 1, 3, 2, 4).reshape(U * 16, 36)
            data = (S @ blocks).reshape(-1, 6, 6)
        else:
            alpha = np.zeros((T, 4, 8))
            nint = np.zeros((T, 4))
            blocks = np.empty((T, 4, 4, 6, 6))
            keep = T * 576 * 8 <= _KEEP_BYTES
            self._Ke = np.empty((T, 24, 24)) if keep else None
            for s in range(0, T, _CHUNK):
                sl = slice(s, min(s + _CHUNK, T))
                Kg, rec = self._element_matrices(sl)
                n = Kg.shape[0]
                if keep:
                    self._Ke[sl] = Kg
                blocks[sl] = Kg.reshape(n, 4, 6, 4, 6).transpose(0, 1, 3, 2, 4)
                alpha[sl] = rec["alpha"]
                nint[sl] = rec["nint"]
            S = sp.csr_matrix((np.ones(T * 16), (inv.ravel(), np.arange(T * 16))), shape=(len(uk), T * 16))
            data = (S @ blocks.reshape(T * 16, 36)).reshape(-1, 6, 6)
        row, col = np.divmod(uk, P)
        indptr = np.searchsorted(row, np.arange(P + 1))
        K = sp.bsr_matrix((data, col, indptr), shape=(6 * P, 6 * P)).tocsr()
        return K, alpha, nint

    def _distinct(self):
        """(U,) one element of every congruent class and (T,) the class of each element, or
        (None, None) when more than half of the elements are distinct."""
        T = len(self.conn)
        if T < 64:
            return None, None
        et = self.E * self.t
        if et.max() > SHARED_CONTRAST * et.min():
            # a congruent class differs by up to 1e-9 of its elements' size: a stiff part's
            # matrix error would reach the soft parts' stiffness (rigid rotations no longer
            # exactly free); every element forms its own
            return None, None
        rel = (self.xl[:, 1:] - self.xl[:, :1]).reshape(T, 6)
        # corners to 1e-9 of the element's size class (a power of two), so that gmsh's
        # round-off (~1e-11 of the element on a structured patch) does not split a class
        size = np.floor(np.log2(np.maximum(np.abs(rel).max(axis=1), 1e-300))).astype(np.int64)
        grid = np.rint(rel / (1e-9 * np.exp2(size))[:, None]).astype(np.int64)
        mat = np.column_stack([self.E, self.nu, self.t]).view(np.int64)  # exact bit patterns
        keys = np.column_stack([grid, size, mat, self.part])
        _, rep, which = np.unique(keys, axis=0, return_index=True, return_inverse=True)
        if len(rep) > T // 2:
            return None, None
        return rep, which.ravel()

    def _element_K(self, sl):
        """Global element matrices of the elements ``sl`` (kept, distinct or formed again)."""
        if self._distinct_K is not None:
            return self._distinct_K[self._which[sl]]
        if self._Ke is not None:
            return self._Ke[sl]
        return self._element_matrices(sl)[0]

    def _element_matrices(self, sl):
        K, rec = mitc4_stiffness(
            self.xl[sl], E=self.E[sl], nu=self.nu[sl], thickness=self.t[sl],
            shear_factor=self.shear_factor, drilling=self.drilling,
        )
        return _rotate(K, self.R[sl]), rec

    def internal_force(self, u: np.ndarray) -> np.ndarray:
        """(P * 6,) K u summed element by element in difference form (:meth:`element_forces`)."""
        T = len(self.conn)
        fe = self.element_forces(u)
        dofs = (6 * self.conn[:, :, None] + np.arange(6)).reshape(T, 24)
        out = np.bincount(dofs.ravel(), weights=fe.ravel(), minlength=self.ndof)
        if self.springs is not None:
            out += self.springs.K @ np.asarray(u, float).ravel()
        return out

    def element_forces(self, u: np.ndarray) -> np.ndarray:
        """(T, 24) every element's K_e u_e in global axes (force, moment per corner node).

        Each element's displacement has the rigid motion of its first node (translation and
        small rotation) taken out before the product: K_e annihilates it exactly, and without
        it the large membrane and shear terms of thin shells cancel in floating point, which
        limits the residual and the equilibrium of the reactions to ~1e-9.
        """
        T = len(self.conn)
        U = u.reshape(-1, 6)[self.conn]  # (T, 4, 6)
        X = self.surface.nodes[self.conn]
        th0 = U[:, 0, 3:]
        rigid = np.concatenate(
            [U[:, :1, :3] + np.cross(th0[:, None, :], X - X[:, :1]), np.broadcast_to(th0[:, None, :], (T, 4, 3))],
            axis=2,
        )
        d = (U - rigid).reshape(T, 24)
        fe = np.empty((T, 24))
        for s in range(0, T, _CHUNK):
            sl = slice(s, min(s + _CHUNK, T))
            fe[sl] = np.einsum("tij,tj->ti", self._element_K(sl), d[sl])
        return fe

    # ------------------------------------------------------------------ loads
    def load_vector(self, loads) -> np.ndarray:
        """(P * 6,) consistent nodal forces of the loads' part tractions and point loads.

        ``loads`` is a :class:`~hexfem.fem.problem.Loads`, a
        :class:`~hexfem.fem.loading.LoadCase` or resolved
        :class:`~hexfem.fem.loading.FaceLoads`: anything with ``face_traction(structure)``
        ((F, 3) force per unit area of every part) and ``point_loads`` ((k, 6)).
        """
        P = self.n_nodes
        f = np.zeros((P, 6))
        fe = self.element_loads(loads)
        for i in range(3):
            f[:, i] = np.bincount(self.conn.ravel(), weights=fe[:, :, i].ravel(), minlength=P)
        if len(loads.point_loads):
            pts = np.asarray(loads.point_loads, float)
            idx = point_load_nodes(self.surface.nodes, self.conn, pts[:, :3])
            np.add.at(f[:, :3], idx, pts[:, 3:6])
        f[:, :3] += self._lumped_forces(loads)
        return f.ravel()

    def element_loads(self, loads) -> np.ndarray:
        """(T, 4, 3) every element's consistent nodal forces of the part tractions (no point loads, no line masses)."""
        force = np.asarray(loads.face_traction(self.structure), float)[self.part]  # (T, 3) per unit area
        return self.nint[:, :, None] * force[:, None, :]

    def _lumped_forces(self, loads) -> np.ndarray:
        """(P, 3) the weight of the structure's lumped line masses (joints), with the self-weight."""
        st = self.structure
        g = line_mass_gravity(loads)
        if self.springs is not None and np.any(g):
            bodies = self.springs.nodal_loads(g)  # the joint bodies' weights, through their springs
            return bodies + self._line_forces(g) if len(st.line_mass_kg) else bodies
        if not (len(st.line_mass_kg) and np.any(g)):
            return np.zeros((self.n_nodes, 3))
        return self._line_forces(g)

    def _line_forces(self, g) -> np.ndarray:
        st = self.structure
        lo, hi = st.mesh.bounding_box
        tol = 1e-6 * (float(np.max(hi - lo)) or 1.0)
        if self._line_weights is None:  # the nodes on every line mass: the same for every load case
            self._line_weights = line_mass_weights(self.surface.nodes, st.line_mass_segments, tol=tol)
        return line_mass_forces(self.surface.nodes, st.line_mass_segments, st.line_mass_kg, g, tol=tol,
                                weights=self._line_weights)

    def applied_total(self, loads) -> np.ndarray:
        """(3,) total applied force in N from the structure's geometry (not from the mesh)."""
        mesh = self.structure.mesh
        total = (np.asarray(loads.face_traction(self.structure), float) * mesh.face_areas[:, None]).sum(axis=0)
        if len(loads.point_loads):
            total = total + np.asarray(loads.point_loads, float)[:, 3:6].sum(axis=0)
        total = total + self.structure.lumped_mass_kg * line_mass_gravity(loads)
        return total

    # ------------------------------------------------------------------ stresses
    def surface_stresses(self, u: np.ndarray) -> dict:
        """Plane stresses on the top and bottom surfaces in the part frames.

        Returns (T, 4, 3) arrays 'top_gauss', 'bottom_gauss' (sxx, syy, sxy at the 2 x 2 Gauss
        points), 'top_corner', 'bottom_corner' (extrapolated to the corners), (T, 3)
        'top_centre', 'bottom_centre' (at the element centre), plus
        'membrane' and 'moment' (T, 4, 3) resultants at the Gauss points (N/m, N m/m).
        """
        U = u.reshape(-1, 6)[self.conn]  # (T, 4, 6) global
        ul = np.concatenate(
            [np.einsum("tij,taj->tai", self.R, U[..., :3]), np.einsum("tij,taj->tai", self.R, U[..., 3:])],
            axis=2,
        ).reshape(len(self.conn), 24)
        um = ul[:, _MEM]
        ub = ul[:, _BEND]
        a = np.einsum("tij,tj->ti", self.alpha, um)
        C = _plane_stress(self.E, self.nu)
        _, d0 = _shape(0.0, 0.0)
        _, det0, inv0 = _jacobian(self.xl, d0)
        top, bot, Nm, Mm = [], [], [], []
        for xi, eta in np.vstack([_GP, [[0.0, 0.0]]]):
            _, dnat = _shape(xi, eta)
            _, det, inv = _jacobian(self.xl, dnat)
            dxy = inv @ dnat
            em = np.einsum("tik,tk->ti", _membrane_b(dxy), um)
            em += np.einsum("tik,tk->ti", _incompatible_b(xi, eta, inv0, det0, det), a)
            kb = np.einsum("tik,tk->ti", _bending_b(dxy), ub)
            sm = np.einsum("tij,tj->ti", C, em)
            sb = np.einsum("tij,tj->ti", C, kb)
            half = 0.5 * self.t[:, None]
            top.append(sm + half * sb)
            bot.append(sm - half * sb)
            Nm.append(sm * self.t[:, None])
            Mm.append(sb * (self.t**3 / 12.0)[:, None])
        top_c, bot_c = top.pop(), bot.pop()
        Nm.pop()
        Mm.pop()
        top, bot = np.stack(top, 1), np.stack(bot, 1)
        # extrapolate Gauss values (a bilinear field in Gauss-point coordinates) to corners
        L = 0.25 * (1 + np.sqrt(3) * _XI[:, None] * np.sign(_GP[None, :, 0])) * (
            1 + np.sqrt(3) * _ETA[:, None] * np.sign(_GP[None, :, 1])
        )
        return {
            "top_gauss": top,
            "bottom_gauss": bot,
            "top_centre": top_c,
            "bottom_centre": bot_c,
            "top_corner": np.einsum("ag,tgi->tai", L, top),
            "bottom_corner": np.einsum("ag,tgi->tai", L, bot),
            "membrane": np.stack(Nm, 1),
            "moment": np.stack(Mm, 1),
        }


def shell_operator(structure: Structure, surface: SurfaceMesh, *, shear_factor: float = 5.0 / 6.0,
                   drilling: float = 1e-2) -> ShellOperator:
    """Assemble the flat-shell stiffness of ``structure`` on ``surface``."""
    return ShellOperator(surface, structure, shear_factor=shear_factor, drilling=drilling)


def _von_mises(s):
    return np.sqrt(np.maximum(s[..., 0] ** 2 - s[..., 0] * s[..., 1] + s[..., 1] ** 2 + 3 * s[..., 2] ** 2, 0))


def _principal(s):
    c = 0.5 * (s[..., 0] + s[..., 1])
    r = np.hypot(0.5 * (s[..., 0] - s[..., 1]), s[..., 2])
    return np.stack([c + r, c - r], -1)


def _to_global_tensor(s, R):
    """Plane stress (..., 3) in frames R (..., 3, 3) -> global symmetric tensor, Voigt
    (xx, yy, zz, xy, yz, xz) as ParaView orders it."""
    S = np.zeros(s.shape[:-1] + (3, 3))
    S[..., 0, 0] = s[..., 0]
    S[..., 1, 1] = s[..., 1]
    S[..., 0, 1] = S[..., 1, 0] = s[..., 2]
    G = np.einsum("...ki,...kl,...lj->...ij", R, S, R)
    return np.stack([G[..., 0, 0], G[..., 1, 1], G[..., 2, 2], G[..., 0, 1], G[..., 1, 2], G[..., 0, 2]], -1)


def support_mask(nodes: np.ndarray, supports, *, scale: float) -> np.ndarray:
    """(P, 6) fixed components of every node from a list of Support."""
    fixed = np.zeros((len(nodes), 6), dtype=bool)
    tol = 1e-6 * scale
    for s in supports:
        if not isinstance(s, Support):
            raise InputError(f"supports must be Support objects (see parse_support), got {type(s).__name__}")
        m = s.node_mask(nodes, tol=tol)
        if not np.any(m):
            raise InputError(f"support {s.label or s!r} holds no node of the mesh")
        fixed[m] |= np.asarray(s.fixed, dtype=bool)[None, :6]
    return fixed


#: Relative face planarity (corner distance to the face plane / mean edge length) above
#: which the flat-shell model refuses a face, and above which it warns.
PLANARITY_LIMIT = 0.01
PLANARITY_WARN = 1e-6


def _check_planar(mesh) -> None:
    absolute, relative = mesh.face_planarity()
    if not relative.size:
        return
    worst = int(np.argmax(relative))
    if relative[worst] > PLANARITY_LIMIT:
        raise InputError(
            f"face {worst} is not planar: a corner lies {absolute[worst]:.3g} m off its plane "
            f"({100 * relative[worst]:.2g} % of its mean edge); the shell model needs planar "
            "panels (run hexfem planarize first)"
        )
    if relative[worst] > PLANARITY_WARN:
        import warnings

        warnings.warn(
            f"face {worst} deviates from its plane by {absolute[worst]:.3g} m "
            f"({relative[worst]:.2g} of its mean edge); flat shells approximate it",
            GeometryWarning,
            stacklevel=caller_stacklevel(),
        )


def solve_shell(
    structure: Structure,
    supports,
    loads: Loads,
    *,
    mesh_size: float | None = None,
    surface: SurfaceMesh | None = None,
    shear_factor: float = 5.0 / 6.0,
    drilling: float = 1e-2,
    solver: str = "auto",
) -> FemResult:
    """Linear static analysis of the structure as a folded plate of flat MITC4 shells.

    Parameters
    ----------
    structure : Structure
        Planar parts with thickness and material.
    supports : Support or sequence of Support
    loads : Loads
    mesh_size : float
        Target element size in m (gmsh quads); not needed when ``surface`` is given.
    surface : SurfaceMesh, optional
        A ready quad mesh of the structure's faces (e.g. a structured plate mesh).
    shear_factor : float
        Transverse shear correction (5/6).
    drilling : float
        Hughes-Brezzi drilling penalty as a fraction of G.
    solver : str
        See :func:`hexfem.fem.solve.solve_spd`.

    Returns
    -------
    FemResult
        model 'shell-mitc4'; point_data: 'rotation' (rad), 'von_mises_top_pa',
        'von_mises_bottom_pa', 'principal_top_pa', 'principal_bottom_pa' (in-plane
        sigma_1 >= sigma_2), 'stress_top_pa', 'stress_bottom_pa' (global tensors, Voigt
        xx yy zz xy yz xz), 'utilisation', 'reaction_moment' (N m); cell_data: 'part',
        'part_kind' (0 panel, 1 wall), 'thickness_m', 'von_mises_top_pa',
        'von_mises_bottom_pa', 'utilisation' (largest over the element's Gauss points),
        'von_mises_max_pa', 'utilisation_max' (largest over its Gauss points and its corners'
        recovered values, both faces: their maximum is ``von_mises_max``).
    """
    timings: dict[str, float] = {}
    if not isinstance(structure, Structure):
        raise InputError(f"structure must be a Structure, got {type(structure).__name__}")
    if not (hasattr(loads, "face_traction") and hasattr(loads, "point_loads")):
        raise InputError(f"loads must be a Loads (see parse_loads), a LoadCase or FaceLoads "
                         f"(see hexfem.fem.loading), got {type(loads).__name__}")
    supports = [supports] if isinstance(supports, Support) else list(supports)
    if not supports:
        raise InputError("no supports given; a structure needs supports (e.g. 'corners:pinned')")
    _check_planar(structure.mesh)
    if surface is None:
        if mesh_size is None:
            raise InputError("mesh_size is required (element size in m)")
        t0 = time.perf_counter()
        surface = mesh_parts(structure.mesh, mesh_size=mesh_size, element="quad")
        timings["mesh"] = time.perf_counter() - t0
    else:
        timings["mesh"] = float(surface.time_s)
    nodes = np.asarray(surface.nodes)
    lo, hi = structure.mesh.bounding_box
    scale = float(np.max(hi - lo)) or 1.0

    fixed = support_mask(nodes, supports, scale=scale)
    check_rigid_modes(nodes, surface.elements, fixed)

    op = shell_operator(structure, surface, shear_factor=shear_factor, drilling=drilling)
    t0 = time.perf_counter()
    f = op.load_vector(loads)
    timings["assemble"] = op.assemble_time + time.perf_counter() - t0
    log.info("shell: %d nodes, %d elements, %d DOFs assembled in %.2f s",
             op.n_nodes, len(op.conn), op.ndof, timings["assemble"])

    t0 = time.perf_counter()
    free = ~fixed.ravel()
    Kff = op.K[free][:, free]
    B = None
    if solver == "cg-amg":
        B = rigid_body_modes(nodes, 6)[free]
    ff = f[free]

    def residual(x):
        full = np.zeros(op.ndof)
        full[free] = x
        return ff - op.internal_force(full)[free]

    from . import kept

    keep = kept.keeping() and solver != "cg-amg"  # a direct solve's factorisation, for more load cases
    lin = solve_spd(Kff, ff, solver=solver, near_nullspace=B, residual=residual, keep=keep)
    if lin.factor is not None:
        kept.offer(structure, surface, fixed, op, lin.factor, solver=lin.solver)
    u = np.zeros(op.ndof)
    u[free] = lin.x
    timings["solve"] = time.perf_counter() - t0
    log.info("shell: solved with %s in %.2f s (residual %.2g)", lin.solver, timings["solve"], lin.residual)

    t0 = time.perf_counter()
    r = (op.internal_force(u) - f).reshape(-1, 6)
    r[~fixed] = 0.0
    U = u.reshape(-1, 6)
    st = op.surface_stresses(u)
    result = _assemble_result(op, st, U, r, op.applied_total(loads), lin, timings, t0)
    return result


def _assemble_result(op, st, U, r, applied, lin, timings, t0):
    P = op.n_nodes
    point_data = {"rotation": U[:, 3:].copy(), "reaction_moment": r[:, 3:].copy()}
    strength_el = op.strength
    frames = part_frames(op.structure.mesh)
    X = op.surface.nodes[op.conn]
    # sample at the element centres: MITC4 curvatures are constant across the element in the
    # direction of differentiation, so the centre (the Barlow point), not the Gauss points,
    # is where they are accurate
    centre = X.mean(axis=1)[:, None, :]
    both = np.concatenate([st["top_centre"], st["bottom_centre"]], axis=1)[:, None, :]  # (T, 1, 6)
    node, part, rec = patch_recovery(op.conn, op.part, frames, op.surface.nodes, centre, both)
    mat_strength = np.array([m.strength for m in op.structure.materials])[op.structure.material[part]]
    util_node = np.zeros(P)
    vm_max_gauss = 0.0
    cell_vm = {}
    # the recovered value of every element's corners in its own part (row of (node, part))
    n_parts = op.structure.mesh.n_faces
    pair_key = node * n_parts + part
    order_k = np.argsort(pair_key)
    corner_row = order_k[np.searchsorted(pair_key[order_k], op.conn * n_parts + op.part[:, None])]
    cell_corner_vm = np.zeros(len(op.conn))
    for i, side in enumerate(("top", "bottom")):
        s_rec = rec[:, 3 * i : 3 * i + 3]
        vm = _von_mises(s_rec)
        # per node: the part with the largest von Mises stress there
        order = np.lexsort((vm, node))
        last = np.r_[node[order][1:] != node[order][:-1], True]
        pick = order[last]
        vm_node = np.zeros(P)
        vm_node[node[pick]] = vm[pick]
        tensor = np.zeros((P, 6))
        tensor[node[pick]] = _to_global_tensor(s_rec[pick], frames[part[pick]])
        prin = np.zeros((P, 2))
        prin[node[pick]] = _principal(s_rec[pick])
        point_data[f"von_mises_{side}_pa"] = vm_node
        cell_corner_vm = np.maximum(cell_corner_vm, vm[corner_row].max(axis=1))
        point_data[f"principal_{side}_pa"] = prin
        point_data[f"stress_{side}_pa"] = tensor
        u_side = np.zeros(P)
        np.maximum.at(u_side, node, vm / mat_strength)
        util_node = np.maximum(util_node, u_side)
        vg = _von_mises(st[f"{side}_gauss"]).max(axis=1)
        cell_vm[side] = vg
        vm_max_gauss = max(vm_max_gauss, float(vg.max()) if vg.size else 0.0)
    point_data["utilisation"] = util_node
    cell_util = np.maximum(cell_vm["top"], cell_vm["bottom"]) / strength_el
    vm_max = max(vm_max_gauss, float(max(point_data["von_mises_top_pa"].max(), point_data["von_mises_bottom_pa"].max())))
    util_max = max(float(cell_util.max()), float(util_node.max()))
    cell_vm_max = np.maximum(np.maximum(cell_vm["top"], cell_vm["bottom"]), cell_corner_vm)
    cell_data = {
        "part": op.part.copy(),
        "part_kind": op.structure.kind[op.part],
        "thickness_m": op.t.copy(),
        "von_mises_top_pa": cell_vm["top"],
        "von_mises_bottom_pa": cell_vm["bottom"],
        "utilisation": cell_util,
        "von_mises_max_pa": cell_vm_max,
        "utilisation_max": cell_vm_max / strength_el,
    }
    timings["post"] = time.perf_counter() - t0
    return FemResult(
        model="shell-mitc4",
        points=np.asarray(op.surface.nodes).copy(),
        cells={"quad": np.asarray(op.conn).copy()},
        displacement=U[:, :3].copy(),
        reactions=r[:, :3].copy(),
        applied=applied,
        von_mises_max=vm_max,
        utilisation_max=util_max,
        dofs=int(op.ndof),
        elements=int(len(op.conn)),
        point_data=point_data,
        cell_data=cell_data,
        timings=dict(timings),
        solver=lin.to_dict() | {"free_dofs": int(len(lin.x))},
    )
