"""Panel boxes: panels with walls as thin-walled beams against beam theory, shell and solid.

Beam references are derived here in the mid-line idealisation of thin-walled sections (every
plate represented by its mid-line, area = mid-line length x thickness): the section's own
centroid and second moment of area (steiner terms of the flange and the webs), Euler-Bernoulli
midspan deflection 5 q L^4 / (384 E I) of a simply supported beam under its uniform
self-weight q = rho g A, plus the web shear q L^2 / (8 G A_web) with A_web the webs' area
(Timoshenko & Gere, Mechanics of Materials, sec. 9.11 for the shear term).
"""

from __future__ import annotations

import numpy as np
import pytest

from hexfem.fem.problem import PART_PANEL, PART_WALL, Loads, Structure, parse_support
from hexfem.fem.shell import solve_shell
from hexfem.fem.solid import solve_solid
from hexfem.materials import Material
from hexfem.net.polymesh import PolyMesh

PLY = Material("plywood-test", 8.0e9, 0.3, 550.0, 12.0e6)
G_ACC = 9.81


def _section_box(length: float, width: float, depth: float) -> np.ndarray:
    y0, y1 = -width / 2, width / 2
    return np.array([[0, y0, 0], [length, y0, 0], [length, y1, 0], [0, y1, 0],
                     [0, y0, -depth], [length, y0, -depth], [length, y1, -depth], [0, y1, -depth]], float)


def tray(length: float, width: float, depth: float) -> tuple[PolyMesh, np.ndarray]:
    """A panel (z = 0) with a wall hanging from each of its four edges (walls meet at the corners)."""
    v = _section_box(length, width, depth)
    faces = [[0, 1, 2, 3], [0, 4, 5, 1], [2, 6, 7, 3], [1, 5, 6, 2], [3, 7, 4, 0]]
    return PolyMesh.from_faces(v, faces), np.array([PART_PANEL] + [PART_WALL] * 4)


def box_girder(length: float, width: float, depth: float) -> tuple[PolyMesh, np.ndarray]:
    """A panel, two walls along its long edges and a bottom plate joining the walls' bottoms."""
    v = _section_box(length, width, depth)
    faces = [[0, 1, 2, 3], [0, 4, 5, 1], [2, 6, 7, 3], [4, 7, 6, 5]]
    return PolyMesh.from_faces(v, faces), np.array([PART_PANEL, PART_WALL, PART_WALL, PART_WALL])


def simply_supported_ends(mesh: PolyMesh, length: float) -> list:
    """Both end sections held vertically and sideways (planes x = 0 and x = L), one point along x."""
    return [parse_support(mesh, s) for s in ("x=0:uy,uz", f"x={length}:uy,uz", "0:ux")]


def beam_deflection(q: float, length: float, inertia: float, web_area: float, mat: Material) -> float:
    """Midspan deflection of a simply supported beam under a uniform load q [N/m], with web shear."""
    return 5 * q * length**4 / (384 * mat.E * inertia) + q * length**2 / (8 * mat.shear_modulus * web_area)


L, B, H, T = 1.2, 0.16, 0.08, 0.01  # span, panel width, wall depth, thickness [m]


@pytest.fixture(scope="module", params=["shell", "solid"])
def tray_result(request):
    mesh, kind = tray(L, B, H)
    st = Structure(mesh, T, 0, (PLY,), kind)
    solve = solve_shell if request.param == "shell" else solve_solid
    return st, solve(st, simply_supported_ends(mesh, L), Loads(), mesh_size=0.03)


def test_tray_with_end_walls_is_a_simply_supported_channel(tray_result):
    # The end walls lie in the support planes x = 0 and x = L (the support holds them as
    # diaphragms) and are not part of the section: a channel of one flange b t and two webs
    # h t, centroid z_c below the flange (mid-line idealisation).
    st, res = tray_result
    a_f, a_w = B * T, H * T
    area = a_f + 2 * a_w
    zc = 2 * a_w * (-H / 2) / area
    inertia = B * T**3 / 12 + a_f * zc**2 + 2 * (T * H**3 / 12 + a_w * (H / 2 + zc) ** 2)
    ref = beam_deflection(PLY.density * G_ACC * area, L, inertia, 2 * a_w, PLY)
    # at midspan, on the two flange-web junctions (the flange's own plate bending between the
    # webs is not a beam quantity)
    _, d = res.displacement_at([[L / 2, -B / 2, 0.0], [L / 2, B / 2, 0.0]])
    # measured +0.60 % (shell), +0.78 % (solid, 23k DOFs); before the solid's plane supports
    # held the parts lying in the support plane as surfaces, the solid clamped the webs' ends
    # (-67 % on a 4 m tray)
    assert -d[:, 2] == pytest.approx(ref, rel=0.03)
    # all of the dead load: (panel + walls) volume x rho g, to round-off
    volume = T * (L * B + 2 * L * H + 2 * B * H)
    assert -res.applied[2] == pytest.approx(volume * PLY.density * G_ACC, rel=1e-12)
    assert res.equilibrium_error < 1e-10


@pytest.mark.parametrize("model", ["shell", "solid"])
def test_box_girder_against_beam_theory(model):
    # closed box: two flanges b t at z = 0 and z = -h, two webs h t; centroid at -h/2
    mesh, kind = box_girder(L, B, H)
    st = Structure(mesh, T, 0, (PLY,), kind)
    solve = solve_shell if model == "shell" else solve_solid
    res = solve(st, simply_supported_ends(mesh, L), Loads(), mesh_size=0.03)
    a_f, a_w = B * T, H * T
    inertia = 2 * (B * T**3 / 12 + a_f * (H / 2) ** 2) + 2 * T * H**3 / 12
    area = 2 * a_f + 2 * a_w
    ref = beam_deflection(PLY.density * G_ACC * area, L, inertia, 2 * a_w, PLY)
    _, d = res.displacement_at([[L / 2, -B / 2, 0.0], [L / 2, B / 2, 0.0]])
    assert -d[:, 2] == pytest.approx(ref, rel=0.03)  # measured +1.6 % (shell), +1.0 % (solid)
    assert -res.applied[2] == pytest.approx(area * L * PLY.density * G_ACC, rel=1e-12)
    assert res.equilibrium_error < 1e-10
