"""PolyMesh: a polygon mesh of (N, 3) vertices and faces of any size, with its topology."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Iterable, Sequence

import numpy as np
import scipy.sparse as sp

from ..arrays import readonly as _readonly
from ..errors import InputError

__all__ = ["PolyMesh"]


@dataclass(frozen=True, eq=False)
class PolyMesh:
    """A polygon mesh stored in compressed rows.

    Parameters
    ----------
    vertices : (N, 3) float array
        Vertex coordinates in metres.
    face_offsets : (F + 1,) int array
        Face ``f`` has the vertex ids ``face_indices[face_offsets[f]:face_offsets[f + 1]]``,
        in cyclic order (counter-clockwise seen from the side the normal points to).
    face_indices : (M,) int array
        Concatenated vertex ids of all faces.

    Notes
    -----
    Use :meth:`from_faces` to build one from a list of faces. Arrays are read-only; derived
    quantities (edges, normals, boundary...) are computed once on first access.
    """

    vertices: np.ndarray
    face_offsets: np.ndarray
    face_indices: np.ndarray

    def __post_init__(self) -> None:
        v = np.asarray(self.vertices, dtype=np.float64)
        if v.ndim != 2 or v.shape[1] != 3:
            raise InputError(f"vertices must have shape (N, 3), got {v.shape}")
        if not np.all(np.isfinite(v)):
            bad = int(np.argwhere(~np.isfinite(v))[0, 0])
            raise InputError(f"vertex {bad} has a non-finite coordinate {v[bad].tolist()}")
        off = np.asarray(self.face_offsets, dtype=np.int64)
        idx = np.asarray(self.face_indices, dtype=np.int64)
        if off.ndim != 1 or off.size < 1 or off[0] != 0 or off[-1] != idx.size:
            raise InputError("face_offsets must start at 0 and end at len(face_indices)")
        sizes = np.diff(off)
        if np.any(sizes < 3):
            bad = int(np.argmax(sizes < 3))
            raise InputError(f"face {bad} has {sizes[bad]} vertices; a face needs at least 3")
        if idx.size and (idx.min() < 0 or idx.max() >= v.shape[0]):
            raise InputError(
                f"face vertex ids must lie in [0, {v.shape[0] - 1}], "
                f"got a range [{idx.min()}, {idx.max()}]"
            )
        face_of = np.repeat(np.arange(sizes.size), sizes)
        order = np.lexsort((idx, face_of))
        repeat = (face_of[order][1:] == face_of[order][:-1]) & (idx[order][1:] == idx[order][:-1])
        if np.any(repeat):
            k = order[1:][np.argmax(repeat)]
            raise InputError(f"face {face_of[k]} repeats vertex {idx[k]}: a face visits each of "
                             "its corners once")
        object.__setattr__(self, "vertices", _readonly(v))
        object.__setattr__(self, "face_offsets", _readonly(off))
        object.__setattr__(self, "face_indices", _readonly(idx))

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_faces(
        cls, vertices: np.ndarray, faces: np.ndarray | Iterable[Sequence[int]]
    ) -> "PolyMesh":
        """Build a mesh from vertices and a (F, k) array or a list of vertex-id lists."""
        if isinstance(faces, np.ndarray) and faces.ndim == 2:
            f = faces.astype(np.int64)
            offsets = np.arange(f.shape[0] + 1, dtype=np.int64) * f.shape[1]
            return cls(vertices, offsets, f.ravel())
        faces = [np.asarray(face, dtype=np.int64).ravel() for face in faces]
        sizes = np.array([len(face) for face in faces], dtype=np.int64)
        offsets = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
        idx = np.concatenate(faces) if faces else np.zeros(0, dtype=np.int64)
        return cls(vertices, offsets, idx)

    def with_vertices(self, vertices: np.ndarray) -> "PolyMesh":
        """The same faces on new vertex positions; topology caches are shared."""
        vertices = np.asarray(vertices, dtype=np.float64)
        if vertices.shape != self.vertices.shape:
            raise InputError(
                f"new vertices must have shape {self.vertices.shape}, got {vertices.shape}"
            )
        new = PolyMesh(vertices, self.face_offsets, self.face_indices)
        for name in _TOPOLOGY_CACHES:
            if name in self.__dict__:
                new.__dict__[name] = self.__dict__[name]
        return new

    # ------------------------------------------------------------------ sizes
    @property
    def n_vertices(self) -> int:
        return int(self.vertices.shape[0])

    @property
    def n_faces(self) -> int:
        return int(self.face_offsets.size - 1)

    @property
    def n_edges(self) -> int:
        return int(self.edges.shape[0])

    @cached_property
    def face_sizes(self) -> np.ndarray:
        """(F,) number of vertices of each face."""
        return _readonly(np.diff(self.face_offsets))

    @property
    def is_uniform(self) -> bool:
        """True when every face has the same number of vertices."""
        return self.n_faces == 0 or bool(np.all(self.face_sizes == self.face_sizes[0]))

    @property
    def faces_array(self) -> np.ndarray:
        """(F, k) face array; only for meshes whose faces all have k vertices."""
        if not self.is_uniform:
            raise InputError("faces_array needs faces of one size; this mesh mixes sizes")
        k = int(self.face_sizes[0]) if self.n_faces else 0
        return self.face_indices.reshape(self.n_faces, k)

    @property
    def faces(self) -> list[np.ndarray]:
        """List of (k,) vertex-id arrays, one per face."""
        return np.split(self.face_indices, self.face_offsets[1:-1])

    # ------------------------------------------------------------------ half-edges
    @cached_property
    def halfedge_face(self) -> np.ndarray:
        """(M,) face of each half-edge (half-edge m runs from face_indices[m] to its next)."""
        return _readonly(np.repeat(np.arange(self.n_faces), self.face_sizes))

    @cached_property
    def halfedge_next(self) -> np.ndarray:
        """(M,) position in face_indices of the next corner of the same face."""
        m = np.arange(self.face_indices.size)
        nxt = m + 1
        last = self.face_offsets[1:] - 1
        nxt[last] = self.face_offsets[:-1]
        return _readonly(nxt)

    @cached_property
    def halfedges(self) -> np.ndarray:
        """(M, 2) directed edges (tail, head) in face order."""
        return _readonly(np.column_stack([self.face_indices, self.face_indices[self.halfedge_next]]))

    @cached_property
    def _edge_data(self) -> tuple[np.ndarray, np.ndarray]:
        he = self.halfedges
        key = np.sort(he, axis=1)
        edges, inverse = np.unique(key, axis=0, return_inverse=True)
        return edges.astype(np.int64), inverse.ravel().astype(np.int64)

    @cached_property
    def edges(self) -> np.ndarray:
        """(E, 2) undirected edges with ``edges[:, 0] < edges[:, 1]``, sorted."""
        return _readonly(self._edge_data[0])

    @cached_property
    def halfedge_edge(self) -> np.ndarray:
        """(M,) index into :attr:`edges` of each half-edge."""
        return _readonly(self._edge_data[1])

    @cached_property
    def edge_face_count(self) -> np.ndarray:
        """(E,) number of faces that use each edge (1 on the boundary, 2 inside)."""
        return _readonly(np.bincount(self.halfedge_edge, minlength=self.n_edges))

    @cached_property
    def edge_faces(self) -> np.ndarray:
        """(E, 2) faces on either side of each edge.

        Column 0 is the face that traverses the edge from its lower to its higher vertex id,
        column 1 the face that traverses it the other way; -1 where there is none.
        """
        if not self.is_manifold:
            raise InputError("edge_faces needs a manifold mesh (no edge in more than 2 faces)")
        out = -np.ones((self.n_edges, 2), dtype=np.int64)
        forward = self.halfedges[:, 0] < self.halfedges[:, 1]
        out[self.halfedge_edge[forward], 0] = self.halfedge_face[forward]
        out[self.halfedge_edge[~forward], 1] = self.halfedge_face[~forward]
        return _readonly(out)

    @property
    def is_manifold(self) -> bool:
        """True when no edge is shared by more than two faces."""
        return bool(np.all(self.edge_face_count <= 2))

    @property
    def is_oriented(self) -> bool:
        """True when every directed edge occurs at most once (consistent orientation)."""
        he = self.halfedges
        uniq = np.unique(he, axis=0)
        return bool(uniq.shape[0] == he.shape[0])

    @property
    def euler_characteristic(self) -> int:
        """V - E + F (1 for a disc, 2 for a sphere)."""
        used = np.unique(self.face_indices).size
        return int(used - self.n_edges + self.n_faces)

    # ------------------------------------------------------------------ boundary & graphs
    @cached_property
    def boundary_edge_mask(self) -> np.ndarray:
        """(E,) True for edges used by exactly one face."""
        return _readonly(self.edge_face_count == 1)

    @cached_property
    def boundary_vertices(self) -> np.ndarray:
        """Sorted ids of the vertices on a boundary edge."""
        return _readonly(np.unique(self.edges[self.boundary_edge_mask]))

    @cached_property
    def boundary_loops(self) -> tuple[np.ndarray, ...]:
        """Boundary loops as ordered vertex ids, following the faces' orientation."""
        he = self.halfedges
        on_boundary = self.boundary_edge_mask[self.halfedge_edge]
        tails, heads = he[on_boundary, 0], he[on_boundary, 1]
        nxt = dict(zip(tails.tolist(), heads.tolist()))
        loops, seen = [], set()
        for start in tails.tolist():
            if start in seen:
                continue
            loop, v = [], start
            while v not in seen:
                seen.add(v)
                loop.append(v)
                v = nxt.get(v, start)
            loops.append(np.array(loop, dtype=np.int64))
        return tuple(loops)

    @cached_property
    def vertex_valence(self) -> np.ndarray:
        """(N,) number of edges at each vertex."""
        return _readonly(np.bincount(self.edges.ravel(), minlength=self.n_vertices))

    @cached_property
    def face_adjacency(self) -> np.ndarray:
        """(K, 2) pairs of faces that share an edge (the dual graph; the hexagon graph)."""
        ef = self.edge_faces
        inner = np.all(ef >= 0, axis=1)
        return _readonly(np.sort(ef[inner], axis=1))

    @cached_property
    def incidence(self) -> sp.csr_matrix:
        """(E, N) signed edge-vertex incidence: -1 at ``edges[:, 0]``, +1 at ``edges[:, 1]``."""
        e = self.n_edges
        rows = np.repeat(np.arange(e), 2)
        data = np.tile([-1.0, 1.0], e)
        return sp.csr_matrix((data, (rows, self.edges.ravel())), shape=(e, self.n_vertices))

    @cached_property
    def vertex_face(self) -> sp.csr_matrix:
        """(N, F) vertex-face incidence (1 where the vertex is a corner of the face)."""
        m = self.face_indices.size
        return sp.csr_matrix(
            (np.ones(m), (self.face_indices, self.halfedge_face)),
            shape=(self.n_vertices, self.n_faces),
        )

    # ------------------------------------------------------------------ geometry
    def face_reduce(self, values: np.ndarray) -> np.ndarray:
        """Sum per-corner values (M, ...) over each face -> (F, ...)."""
        return np.add.reduceat(values, self.face_offsets[:-1], axis=0)

    @cached_property
    def face_centroids(self) -> np.ndarray:
        """(F, 3) mean of each face's vertices."""
        s = self.face_reduce(self.vertices[self.face_indices])
        return _readonly(s / self.face_sizes[:, None])

    @cached_property
    def face_vector_areas(self) -> np.ndarray:
        """(F, 3) Newell vector area: area times unit normal (exact for planar faces)."""
        c = np.repeat(self.face_centroids, self.face_sizes, axis=0)
        p = self.vertices[self.halfedges[:, 0]] - c
        q = self.vertices[self.halfedges[:, 1]] - c
        return _readonly(0.5 * self.face_reduce(np.cross(p, q)))

    @cached_property
    def face_areas(self) -> np.ndarray:
        """(F,) face areas in m^2 (of the Newell projection for non-planar faces)."""
        return _readonly(np.linalg.norm(self.face_vector_areas, axis=1))

    @cached_property
    def face_normals(self) -> np.ndarray:
        """(F, 3) unit Newell normals; zero rows for degenerate faces."""
        a = self.face_areas
        with np.errstate(invalid="ignore", divide="ignore"):
            n = np.where(a[:, None] > 0, self.face_vector_areas / a[:, None], 0.0)
        return _readonly(n)

    @cached_property
    def vertex_normals(self) -> np.ndarray:
        """(N, 3) unit vertex normals: mean of the unit normals of the adjacent faces."""
        n = self.vertex_face @ self.face_normals
        norm = np.linalg.norm(n, axis=1, keepdims=True)
        with np.errstate(invalid="ignore", divide="ignore"):
            return _readonly(np.where(norm > 0, n / norm, 0.0))

    @cached_property
    def edge_lengths(self) -> np.ndarray:
        """(E,) edge lengths in m."""
        d = self.vertices[self.edges[:, 1]] - self.vertices[self.edges[:, 0]]
        return _readonly(np.linalg.norm(d, axis=1))

    @cached_property
    def face_mean_edge_lengths(self) -> np.ndarray:
        """(F,) mean length of each face's edges in m."""
        lengths = self.edge_lengths[self.halfedge_edge]
        return _readonly(self.face_reduce(lengths) / self.face_sizes)

    def face_planes(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Least-squares plane of every face.

        Returns
        -------
        normals : (F, 3)
            Unit normals, oriented like the Newell normal.
        offsets : (F,)
            ``d`` in ``n . x + d = 0``.
        distances : (M,)
            Signed distance of each face corner to its face's plane, in m.
        """
        normals = np.zeros((self.n_faces, 3))
        for k in np.unique(self.face_sizes):
            sel = np.flatnonzero(self.face_sizes == k)
            idx = self.face_offsets[sel][:, None] + np.arange(k)
            pts = self.vertices[self.face_indices[idx]]
            pts = pts - pts.mean(axis=1, keepdims=True)
            _, _, vt = np.linalg.svd(pts, full_matrices=False)
            normals[sel] = vt[:, -1, :]
        flip = np.einsum("ij,ij->i", normals, self.face_vector_areas) < 0
        normals[flip] *= -1
        offsets = -np.einsum("ij,ij->i", normals, self.face_centroids)
        corner_n = np.repeat(normals, self.face_sizes, axis=0)
        corner_d = np.repeat(offsets, self.face_sizes)
        dist = np.einsum("ij,ij->i", corner_n, self.vertices[self.face_indices]) + corner_d
        return normals, offsets, dist

    def face_planarity(self) -> tuple[np.ndarray, np.ndarray]:
        """Per-face planarity: largest corner distance to the face's least-squares plane.

        Returns
        -------
        absolute : (F,)
            In metres.
        relative : (F,)
            Divided by the face's mean edge length.
        """
        _, _, dist = self.face_planes()
        absolute = np.maximum.reduceat(np.abs(dist), self.face_offsets[:-1])
        with np.errstate(invalid="ignore", divide="ignore"):
            relative = np.where(
                self.face_mean_edge_lengths > 0, absolute / self.face_mean_edge_lengths, 0.0
            )
        return absolute, relative

    @property
    def bounding_box(self) -> tuple[np.ndarray, np.ndarray]:
        """(min, max) corners of the axis-aligned bounding box."""
        return self.vertices.min(axis=0), self.vertices.max(axis=0)

    def summary(self) -> dict:
        """Counts and sizes as a JSON-ready dict."""
        lo, hi = self.bounding_box
        return {
            "counts": {
                "vertices": self.n_vertices,
                "edges": self.n_edges,
                "faces": self.n_faces,
            },
            "face_sizes": {str(int(k)): int(c) for k, c in zip(*np.unique(self.face_sizes, return_counts=True))},
            "bounding_box_m": [lo.tolist(), hi.tolist()],
        }


_TOPOLOGY_CACHES = (
    "face_sizes",
    "halfedge_face",
    "halfedge_next",
    "halfedges",
    "_edge_data",
    "edges",
    "halfedge_edge",
    "edge_face_count",
    "edge_faces",
    "boundary_edge_mask",
    "boundary_vertices",
    "boundary_loops",
    "vertex_valence",
    "face_adjacency",
    "incidence",
    "vertex_face",
)
