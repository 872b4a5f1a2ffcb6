"""Solid model (TetP2 thin solids): plates and strips against closed forms, equilibrium.

The simply supported square's closed form is hexfem.fem.cases.navier_mindlin_ss: Navier
series (Timoshenko & Woinowsky-Krieger 1959, sec. 30) plus the Mindlin shear term (Wang,
Reddy & Lee 2000, ch. 8), checked against the tabulated coefficients below.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
import pytest

from hexfem.errors import InputError
from hexfem.fem.cases import navier_mindlin_ss, planar_dome, with_edge_walls
from hexfem.fem.problem import PART_PANEL, PART_WALL, Loads, Structure, Support, parse_support
from hexfem.fem.solid import solve_solid
from hexfem.fem.solid_mesh import thin_solid_mesh
from hexfem.net.polymesh import PolyMesh


@dataclass(frozen=True)
class Mat:
    """The fields a Structure needs from a material (SI)."""

    E: float = 1.0e9
    nu: float = 0.3
    density: float = 1000.0
    strength: float = 1.0e7


Q = 1.0e3  # Pa


def rect(a: float, b: float, *, split: int = 1) -> PolyMesh:
    """Rectangle [0, a] x [0, b] at z = 0, normal +z, as ``split`` faces side by side in x."""
    xs = np.linspace(0.0, a, split + 1)
    v = np.array([[x, 0.0, 0.0] for x in xs] + [[x, b, 0.0] for x in xs])
    n = split + 1
    faces = [[i, i + 1, n + i + 1, n + i] for i in range(split)]
    return PolyMesh.from_faces(v, faces)


def rigidity(mat: Mat, h: float) -> float:
    return mat.E * h**3 / (12 * (1 - mat.nu**2))


def centre_deflection(res, x=0.5, y=0.5) -> float:
    _, d = res.displacement_at([[x, y, 0.0]])
    return float(-d[0, 2])


def pressure_only() -> Loads:
    return Loads(self_weight=False, pressure=Q)


@functools.lru_cache(maxsize=None)
def ss_plate(h: float, mesh_size: float, split: int = 1, layers: int = 1):
    """Unit square, hard simple supports ('boundary' pinned), uniform pressure Q (cached)."""
    mesh = rect(1.0, 1.0, split=split)
    st = Structure.panels(mesh, thickness=h, material=Mat())
    sup = parse_support(mesh, "boundary")
    return solve_solid(st, sup, pressure_only(), mesh_size=mesh_size, layers=layers)


# ------------------------------------------------------------------ simply supported plate
def test_navier_series_matches_tabulated_coefficients():
    # Timoshenko & Woinowsky-Krieger Table 8: 0.00406; FEM-NOTES: 0.00406235 + 0.021051 (h/a)^2
    assert navier_mindlin_ss(0.0, nu=0.3) == pytest.approx(0.00406235, rel=2e-6)
    corr = navier_mindlin_ss(0.1, nu=0.3) - navier_mindlin_ss(0.0, nu=0.3)
    assert corr == pytest.approx(0.021051e-2, rel=1e-3)


def test_simply_supported_plate_hard_supports_mindlin():
    # a/h = 20, in-plane size = h, one prism layer; 'boundary' pinned = hard simple support
    mat, a, h = Mat(), 1.0, 0.05
    res = ss_plate(h, 0.05)
    ref = navier_mindlin_ss(h / a, nu=mat.nu) * Q * a**4 / rigidity(mat, h)
    assert centre_deflection(res) == pytest.approx(ref, rel=0.01)  # measured -0.50 %
    assert res.equilibrium_error < 1e-8
    assert res.applied == pytest.approx([0.0, 0.0, -Q * a * a], rel=1e-12, abs=1e-9)
    assert res.model == "solid-tetp2" and "tetra10" in res.cells


def test_simply_supported_plate_stresses_kirchhoff():
    # Timoshenko & Woinowsky-Krieger Table 8 (nu = 0.3): Mx = My = 0.0479 q a^2 at the centre,
    # corner twisting moment Mxy = R / 2 = 0.0325 q a^2. Fibre stress 6 M / h^2; the centre
    # is equi-biaxial (von Mises = sigma), the corner pure shear (von Mises = sqrt(3) tau).
    mat, a, h = Mat(), 1.0, 0.05
    res = ss_plate(h, 0.05)
    sigma_centre = 6 * 0.0479 * Q * a**2 / h**2
    sigma_corner = math.sqrt(3) * 6 * 0.0325 * Q * a**2 / h**2
    vm = res.point_data["von_mises_pa"]
    bottom = np.argmin(np.linalg.norm(res.points - [0.5, 0.5, -h / 2], axis=1))
    top = np.argmin(np.linalg.norm(res.points - [0.5, 0.5, h / 2], axis=1))
    assert vm[bottom] == pytest.approx(sigma_centre, rel=0.05)  # measured -0.6 %
    assert vm[top] == pytest.approx(sigma_centre, rel=0.05)  # measured -1.1 % (sigma_z = -q)
    assert res.von_mises_max == pytest.approx(sigma_corner, rel=0.05)  # at the corners, -0.3 %
    assert res.utilisation_max == pytest.approx(res.von_mises_max / mat.strength, rel=1e-12)
    # the fibre fields of the column over the centre bracket the mid-surface value
    col = res.cell_data
    assert np.all(col["von_mises_top_pa"] >= 0) and np.all(col["von_mises_bottom_pa"] >= 0)
    assert col["von_mises_max_pa"].max() == res.von_mises_max


def test_simply_supported_plate_thick_two_layers():
    # a/h = 10: the shear part is 5 % of the deflection; two prism layers through the
    # thickness (one layer of P2 tets is too stiff in transverse shear here, about -1.2 %)
    mat, a, h = Mat(), 1.0, 0.1
    res = ss_plate(h, 0.1, layers=2)
    ref = navier_mindlin_ss(h / a, nu=mat.nu) * Q * a**4 / rigidity(mat, h)
    assert centre_deflection(res) == pytest.approx(ref, rel=0.02)  # measured -1.0 %


def test_square_split_in_two_faces_matches_one_face():
    mat, a, h = Mat(), 1.0, 0.05
    out = []
    for split in (1, 2):
        mesh = rect(a, a, split=split)
        st = Structure.panels(mesh, thickness=h, material=mat)
        solid = thin_solid_mesh(mesh, st.thickness, mesh_size=0.05)
        # conforming: the only boundary of the mid-surface is the square's outline
        tri = solid.mid.triangles
        e = np.sort(np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]]), axis=1)
        _, count = np.unique(e, axis=0, return_counts=True)
        boundary_length = 0.0
        edges = np.unique(e, axis=0)[count == 1]
        boundary_length = np.linalg.norm(np.diff(solid.mid.points[edges], axis=1), axis=2).sum()
        assert boundary_length == pytest.approx(4 * a, rel=1e-12)
        out.append(centre_deflection(ss_plate(h, 0.05, split=split)))
    assert out[1] == pytest.approx(out[0], rel=2e-3)  # different gmsh meshes: +0.08 %


def test_observed_convergence_order_three_meshes():
    # r = 2 sequence of in-plane sizes 4h, 2h, h at a/h = 20; p = ln((f3-f2)/(f2-f1)) / ln r,
    # Richardson extrapolation and the fine-grid GCI with safety factor 1.25 (Celik et al. 2008)
    mat, a, h = Mat(), 1.0, 0.05
    f = [centre_deflection(ss_plate(h, s)) for s in (0.2, 0.1, 0.05)]
    ref = navier_mindlin_ss(h / a, nu=mat.nu) * Q * a**4 / rigidity(mat, h)
    assert f[0] < f[1] < f[2] < ref  # monotone from below (stiff coarse meshes)
    p = math.log((f[1] - f[0]) / (f[2] - f[1])) / math.log(2.0)
    assert 1.5 < p < 5.0  # measured 2.4
    extrapolated = f[2] + (f[2] - f[1]) / (2.0**p - 1)
    gci = 1.25 * abs(f[2] - f[1]) / f[2] / (2.0**p - 1)
    assert extrapolated == pytest.approx(ref, rel=0.005)  # measured -0.35 %
    assert gci < 0.01


# ------------------------------------------------------------------ clamped plate, symmetry
def quarter_supports(mesh, edge_dofs: str):
    """Edges x = 0, y = 0 with ``edge_dofs``; symmetry planes x = y = a/2 of a quarter plate."""
    return [
        parse_support(mesh, f"x=0:{edge_dofs}"),
        parse_support(mesh, f"y=0:{edge_dofs}"),
        parse_support(mesh, "x=0.5:ux,ry,rz"),
        parse_support(mesh, "y=0.5:uy,rx,rz"),
    ]


def test_clamped_plate_kirchhoff():
    # Timoshenko & Woinowsky-Krieger Table 35 (clamped square, uniform load): 0.00126 q a^4/D
    # (series value 0.00126532). At a/h = 50 transverse shear adds an estimated +0.3 .. +0.8 %
    # (no closed form for clamped Mindlin plates), so the tolerance is 2 %.
    mat, h = Mat(), 0.02
    mesh = rect(0.5, 0.5)  # quarter of the unit square
    st = Structure.panels(mesh, thickness=h, material=mat)
    res = solve_solid(st, quarter_supports(mesh, "clamped"), pressure_only(), mesh_size=0.04)
    ref = 0.00126532 * Q / rigidity(mat, h)
    assert centre_deflection(res) == pytest.approx(ref, rel=0.02)  # measured -0.7 %
    assert res.equilibrium_error < 1e-8


def test_quarter_plate_symmetry_matches_full_plate_closed_form():
    mat, h = Mat(), 0.05
    mesh = rect(0.5, 0.5)
    st = Structure.panels(mesh, thickness=h, material=mat)
    res = solve_solid(st, quarter_supports(mesh, "pinned"), pressure_only(), mesh_size=0.05)
    ref = navier_mindlin_ss(h, nu=mat.nu) * Q / rigidity(mat, h)
    assert centre_deflection(res) == pytest.approx(ref, rel=0.01)  # measured -0.4 %
    assert res.reaction_total[2] == pytest.approx(Q * 0.25, rel=1e-10)


def test_nearly_incompressible_plate():
    # nu = 0.4999: TetP2 does not lock volumetrically; Mindlin closed form with nu
    mat, h = Mat(nu=0.4999), 0.05
    mesh = rect(0.5, 0.5)
    st = Structure.panels(mesh, thickness=h, material=mat)
    res = solve_solid(st, quarter_supports(mesh, "pinned"), pressure_only(), mesh_size=0.05, layers=2)
    ref = navier_mindlin_ss(h, nu=mat.nu) * Q / rigidity(mat, h)
    assert centre_deflection(res) == pytest.approx(ref, rel=0.02)  # measured -1.2 %
    assert res.solver["backward_error"] < 1e-12
    assert res.equilibrium_error < 1e-8


# ------------------------------------------------------------------ cantilever strip
def test_cantilever_strip_self_weight_timoshenko_beam():
    # nu = 0 removes the plate/beam (anticlastic) ambiguity. Tip deflection of a cantilever
    # under a uniform load q = rho g b h: q L^4 / (8 E I) + q L^2 / (2 kappa G A), kappa = 5/6.
    mat = Mat(nu=0.0)
    length, b, h = 1.0, 0.1, 0.05
    mesh = rect(length, b)
    st = Structure.panels(mesh, thickness=h, material=mat)
    res = solve_solid(st, parse_support(mesh, "x=0:clamped"), Loads(), mesh_size=0.05)
    q = mat.density * 9.81 * b * h
    inertia, area, shear = b * h**3 / 12, b * h, mat.E / 2
    ref = q * length**4 / (8 * mat.E * inertia) + q * length**2 / (2 * 5 / 6 * shear * area)
    _, d = res.displacement_at([[length, 0, 0], [length, b, 0], [length, b / 2, 0]])
    assert -d[:, 2] == pytest.approx(ref, rel=0.01)  # measured -0.05 %
    assert -res.applied[2] == pytest.approx(st.self_weight_n(), rel=1e-12)
    assert res.equilibrium_error < 1e-8


# ------------------------------------------------------------------ folds, tilt, equilibrium
def roof(angle_deg=25.0, width=0.5, length=1.0) -> PolyMesh:
    """Two panels folded along a ridge parallel to y (normals up)."""
    ang = math.radians(angle_deg)
    xr, zr = width * math.cos(ang), width * math.sin(ang)
    v = np.array(
        [[0, 0, 0], [xr, 0, zr], [2 * xr, 0, 0], [0, length, 0], [xr, length, zr], [2 * xr, length, 0]]
    )
    return PolyMesh.from_faces(v, [[0, 1, 4, 3], [1, 2, 5, 4]])


def test_folded_plate_mitre_geometry_and_equilibrium():
    ang, h, p = 25.0, 0.04, 500.0
    mesh = roof(ang)
    st = Structure.panels(mesh, thickness=h, material=Mat())
    solid = thin_solid_mesh(mesh, st.thickness, mesh_size=0.05)
    x = solid.points[solid.tets]
    vol = np.abs(np.einsum("ij,ij->i", np.cross(x[:, 1] - x[:, 0], x[:, 2] - x[:, 0]), x[:, 3] - x[:, 0]))
    # a mitred straight fold keeps the volume area x t exactly
    assert vol.sum() / 6 == pytest.approx(mesh.face_areas.sum() * h, rel=1e-12)
    point = np.array([[0.3 * mesh.vertices[1, 0], 0.7, 0.3 * mesh.vertices[1, 2], 10.0, -20.0, -300.0]])
    loads = Loads(self_weight=True, pressure=p, point_loads=point)
    eaves = Support((True, True, True, False, False, False), points=mesh.vertices[[0, 2, 3, 5]])
    res = solve_solid(st, eaves, loads, mesh_size=0.05)
    # the top face of each panel reaches the outer mitre line: area + t tan(fold / 2) L
    fold = math.radians(2 * ang)
    top_area = mesh.face_areas.sum() + h * math.tan(fold / 2) * 1.0
    expected = np.array([10.0, -20.0, -300.0 - st.self_weight_n() - p * top_area * math.cos(math.radians(ang))])
    assert res.applied == pytest.approx(expected, rel=1e-12, abs=1e-9)
    assert res.equilibrium_error < 1e-8
    assert res.solver["oblique_nodes"] > 0  # pinned points fix the tilted normal through t


def test_moment_equilibrium_point_load():
    mesh = roof()
    st = Structure.panels(mesh, thickness=0.04, material=Mat())
    xyz = np.array([0.2, 0.6, 0.2 * math.tan(math.radians(25.0))])
    force = np.array([30.0, 5.0, -200.0])
    loads = Loads(self_weight=False, point_loads=np.concatenate([xyz, force])[None, :])
    res = solve_solid(st, parse_support(mesh, "y=0"), loads, mesh_size=0.06)
    # the load acts on the line of nodes under the mid-surface node nearest xyz (its weights
    # are symmetric through the thickness, so the resultant passes through that node)
    mid = thin_solid_mesh(mesh, st.thickness, mesh_size=0.06).mid.points
    anchor = mid[np.argmin(np.linalg.norm(mid - xyz, axis=1))]
    moment = np.cross(res.points, res.reactions).sum(axis=0) + np.cross(anchor, force)
    assert np.linalg.norm(moment) < 1e-8 * np.linalg.norm(anchor) * np.linalg.norm(force)
    assert np.linalg.norm(res.reaction_total + force) < 1e-8 * np.linalg.norm(force)


def test_tilted_plate_same_normal_deflection():
    # rigid rotation of the problem: supports become oblique constraints in local frames
    mat, h = Mat(), 0.05
    c, s = math.cos(math.radians(30)), math.sin(math.radians(30))
    rx = np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    c, s = math.cos(math.radians(20)), math.sin(math.radians(20))
    rz = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    rot = rz @ rx
    out = []
    for r in (np.eye(3), rot):
        flat = rect(1.0, 1.0)
        mesh = flat.with_vertices(flat.vertices @ r.T + [0.3, -0.2, 1.0])
        st = Structure.panels(mesh, thickness=h, material=mat)
        res = solve_solid(st, parse_support(mesh, "boundary"), pressure_only(), mesh_size=0.05)
        centre = mesh.vertices.mean(axis=0)
        _, d = res.displacement_at([centre])
        out.append(float(d[0] @ mesh.face_normals[0]))
        assert res.equilibrium_error < 1e-8
    assert res.solver["oblique_nodes"] > 0
    assert out[1] == pytest.approx(out[0], rel=2e-3)


# ------------------------------------------------------------------ fields and errors
def test_result_fields_and_vtu(tmp_path):
    import meshio

    mesh = rect(0.4, 0.2)
    st = Structure.panels(mesh, thickness=0.02, material=Mat())
    res = solve_solid(st, parse_support(mesh, "x=0:clamped"), Loads(), mesh_size=0.05)
    cells = res.cells["tetra10"]
    assert cells.shape == (res.elements, 10)
    p = res.points[cells]
    # VTK tetra10 order: edges (0,1) (1,2) (0,2) (0,3) (1,3) (2,3) at positions 4..9
    for k, (i, j) in enumerate([(0, 1), (1, 2), (0, 2), (0, 3), (1, 3), (2, 3)]):
        assert np.allclose(p[:, 4 + k], 0.5 * (p[:, i] + p[:, j]), atol=1e-14)
    assert res.dofs == 3 * len(res.points)
    assert res.displacement.shape == res.reactions.shape == (len(res.points), 3)
    for name, v in res.cell_data.items():
        assert len(v) == res.elements, name
    assert set(res.timings) == {"mesh", "assemble", "solve", "post"}
    assert res.solver["relative_residual"] < 1e-6 and "name" in res.solver
    res.write_vtu(tmp_path / "solid.vtu")
    back = meshio.read(tmp_path / "solid.vtu")
    assert back.cells[0].type == "tetra10" and len(back.points) == len(res.points)
    s = res.summary()
    assert s["model"] == "solid-tetp2" and s["equilibrium_error"] < 1e-8


def test_input_errors():
    mesh = rect(1.0, 1.0)
    st = Structure.panels(mesh, thickness=0.05, material=Mat())
    sup = parse_support(mesh, "boundary")
    with pytest.raises(InputError, match="mesh_size"):
        solve_solid(st, sup, Loads(), mesh_size=0.0)
    with pytest.raises(InputError, match="order"):
        solve_solid(st, sup, Loads(), mesh_size=0.2, order=3)
    with pytest.raises(InputError, match="rigid-body"):
        solve_solid(st, parse_support(mesh, "0"), Loads(), mesh_size=0.25)
    # two panels oriented against each other across their common edge
    v = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [2, 0, 0], [2, 1, 0]], float)
    flipped = PolyMesh.from_faces(v, [[0, 1, 2, 3], [1, 2, 5, 4]])
    with pytest.raises(InputError, match="face 1 .*wound against their neighbours"):
        Structure.panels(flipped, thickness=0.05, material=Mat())  # refused before any model


def test_hexagon_dome_conforming_and_balanced():
    net, mesh = planar_dome(6, side=2.0, rise=0.4)
    assert mesh.face_planarity()[0].max() < 1e-12
    h = 0.012
    st = Structure.panels(mesh, thickness=h, material=Mat(E=8e9, density=550.0))
    solid = thin_solid_mesh(mesh, st.thickness, mesh_size=0.08)
    # conforming through every fold: the only open facets are top, bottom and the outline
    tet = solid.tets
    faces = np.sort(np.concatenate([tet[:, [0, 1, 2]], tet[:, [0, 1, 3]], tet[:, [0, 2, 3]], tet[:, [1, 2, 3]]]), 1)
    _, count = np.unique(faces, axis=0, return_counts=True)
    tri = solid.mid.triangles
    e = np.sort(np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]]), axis=1)
    _, ecount = np.unique(e, axis=0, return_counts=True)
    assert (count == 1).sum() == 2 * len(tri) + 2 * (ecount == 1).sum()
    assert count.max() == 2
    sup = parse_support(mesh, "corners:pinned", corners=net.corner_vertices)
    res = solve_solid(st, sup, Loads(), mesh_size=0.08)
    # mitred folds keep the volume close to area x t (exact on two-part folds)
    assert -res.applied[2] == pytest.approx(st.self_weight_n(), rel=1e-3)  # measured -0.006 %
    assert res.equilibrium_error < 1e-8
    assert np.all(np.isfinite(res.displacement)) and res.max_displacement > 0


# ------------------------------------------------------------------ walls: junction ties
def t_beam(length=1.0, half_flange=0.05, web=0.1):
    """Flange of two panels (normal +z) and a web wall hanging from their common edge."""
    b, hw = half_flange, web
    v = np.array([[-b, 0, 0], [0, 0, 0], [b, 0, 0], [-b, length, 0], [0, length, 0], [b, length, 0],
                  [0, 0, -hw], [0, length, -hw]], float)
    return PolyMesh.from_faces(v, [[0, 1, 4, 3], [1, 2, 5, 4], [1, 4, 7, 6]])


def test_t_beam_cantilever_web_tied_to_flange():
    # The web is a wall under the edge the two flange panels share (a T-junction): its
    # nodes on the junction follow the flange solid (interpolation ties). Beam theory of the
    # thin-walled T (mid-line areas, nu = 0): q L^4 / (8 E I) + q L^2 / (2 G A_web).
    length, b, hw, tf, tw = 1.0, 0.05, 0.1, 0.01, 0.01
    mesh = t_beam(length, b, hw)
    mat = Mat(nu=0.0)
    st = Structure(mesh, np.array([tf, tf, tw]), 0, (mat,), np.array([PART_PANEL, PART_PANEL, PART_WALL]))
    res = solve_solid(st, parse_support(mesh, "y=0:clamped"), Loads(), mesh_size=0.025)
    a_f, a_w = 2 * b * tf, hw * tw
    zc = a_w * (-hw / 2) / (a_f + a_w)
    inertia = 2 * b * tf**3 / 12 + a_f * zc**2 + tw * hw**3 / 12 + a_w * (hw / 2 + zc) ** 2
    q = mat.density * 9.81 * (a_f + a_w)
    ref = q * length**4 / (8 * mat.E * inertia) + q * length**2 / (2 * mat.E / 2 * a_w)
    _, d = res.displacement_at([[0, length, 0], [0, length, -hw], [b, length, 0]])
    assert -d[:, 2] == pytest.approx(ref, rel=0.015)  # measured +0.36 .. +0.43 %
    assert res.solver["tied_nodes"] > 0
    assert res.equilibrium_error < 1e-8
    assert -res.applied[2] == pytest.approx(st.self_weight_n(), rel=1e-12)


def test_dome_with_walls_balanced():
    # T-junctions under every interior edge, L-junctions along the outline, all tied
    net, mesh = planar_dome(6, side=2.0, rise=0.4)
    wm, kind = with_edge_walls(mesh, 0.06)
    assert wm.edge_face_count.max() == 3
    mat = Mat(E=8e9, density=550.0)
    st = Structure(wm, np.where(kind == PART_PANEL, 0.012, 0.008), 0, (mat,), kind)
    sup = parse_support(wm, "corners:pinned", corners=net.corner_vertices)
    p = 200.0
    res = solve_solid(st, sup, Loads(pressure=p), mesh_size=0.07)
    assert res.equilibrium_error < 1e-8
    assert res.solver["tied_nodes"] > 0
    # the outline walls' outer faces overhang the panels by half the wall's 8 mm; no tied node
    # lies farther from the parts it follows than a wall's thickness (measured 4.24 mm)
    assert 0.004 - 1e-9 <= res.solver["tie_max_gap_m"] <= 0.008
    # self-weight of panels and walls (walls reach the panel mid-surface, as the mid-surface
    # model counts them; measured -0.0005 %), and pressure on the panels' top faces only
    # (walls are tied, not mitred, to the panels): the projected area plus the small mitres
    # of the panel folds (measured +0.18 %)
    top = float(mesh.face_vector_areas[:, 2].sum())
    pressure_z = -res.applied[2] - st.self_weight_n()
    assert 1.0 < pressure_z / (p * top) < 1.005
    walls = res.cell_data["kind"] == PART_WALL
    assert walls.any() and np.all(res.cell_data["part"][walls] >= mesh.n_faces)


def test_mitre_of_unequal_thicknesses_keeps_volume():
    # at a fold of 2 x 40 degrees the corner nodes reach both offset faces exactly, so the
    # solid of each panel is its mid-surface prism cut by the mitre plane: volume = sum A t
    mesh = roof(40.0)
    thickness = np.array([0.04, 0.015])
    solid = thin_solid_mesh(mesh, thickness, mesh_size=0.1)
    x = solid.points[solid.tets]
    vol = np.abs(np.einsum("ij,ij->i", np.cross(x[:, 1] - x[:, 0], x[:, 2] - x[:, 0]), x[:, 3] - x[:, 0]))
    assert vol.sum() / 6 == pytest.approx(float(mesh.face_areas @ thickness), rel=1e-12)
    # every node of a panel's top face is at +t/2 from its plane
    top = solid.node_zeta == 0.5
    for f in (0, 1):
        on = np.isin(solid.node_mid, np.unique(solid.mid.triangles[solid.mid.part == f])) & top
        dist = (solid.points[on] - mesh.vertices[mesh.faces[f][0]]) @ mesh.face_normals[f]
        assert np.allclose(dist, thickness[f] / 2, atol=1e-12)


def test_channel_cantilever_walls_tied_along_outline():
    # a panel with a wall hanging from each long edge (two L-junctions, tied): beam theory of
    # the thin-walled channel (mid-line areas, nu = 0) with the shear area of the webs
    length, b, hw, tf, tw = 1.0, 0.1, 0.06, 0.012, 0.008
    v = np.array([[-b, 0, 0], [b, 0, 0], [b, length, 0], [-b, length, 0],
                  [-b, 0, -hw], [-b, length, -hw], [b, 0, -hw], [b, length, -hw]], float)
    mesh = PolyMesh.from_faces(v, [[0, 1, 2, 3], [0, 3, 5, 4], [1, 6, 7, 2]])
    mat = Mat(nu=0.0)
    st = Structure(mesh, np.array([tf, tw, tw]), 0, (mat,), np.array([PART_PANEL, PART_WALL, PART_WALL]))
    res = solve_solid(st, parse_support(mesh, "y=0:clamped"), Loads(), mesh_size=0.025)
    a_f, a_w = 2 * b * tf, hw * tw
    area = a_f + 2 * a_w
    zc = 2 * a_w * (-hw / 2) / area
    inertia = 2 * b * tf**3 / 12 + a_f * zc**2 + 2 * (tw * hw**3 / 12 + a_w * (hw / 2 + zc) ** 2)
    q = mat.density * 9.81 * area
    ref = q * length**4 / (8 * mat.E * inertia) + q * length**2 / (2 * mat.E / 2 * 2 * a_w)
    _, d = res.displacement_at([[0, length, 0]])
    assert -d[0, 2] == pytest.approx(ref, rel=0.02)  # measured +0.88 % (shell model +0.85 %)
    assert res.solver["tied_nodes"] > 0 and res.equilibrium_error < 1e-8
