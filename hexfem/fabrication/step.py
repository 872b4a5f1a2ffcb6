"""STEP assembly of the parts through gmsh's OpenCASCADE kernel, built face by face without booleans."""

from __future__ import annotations

import contextlib
import logging
import time
from pathlib import Path

import numpy as np

from .stage import Fabrication
from ..units import MM

__all__ = ["write_step"]

log = logging.getLogger("hexfem")


def _occ_panels(occ, fab: Fabrication, holes: bool) -> list[int]:
    """Panels as B-rep solids built face by face (no booleans): the outline on the face plane,
    the bevelled top outline, a side face per edge (planar on the exact axes, else a ruled
    surface); with ``holes`` circular loops on both and a bore square to them."""
    pan = fab.parts.panels
    h = pan.holes
    groups = h.grouped(pan.count)
    out = []
    for f in range(pan.count):
        n = pan.normal[f]
        s = slice(pan.offsets[f], pan.offsets[f + 1])
        bottom, top = pan.bottom[s] * MM, pan.top[s] * MM
        k = len(bottom)
        pb = [occ.addPoint(*q) for q in bottom]
        pt = [occ.addPoint(*q) for q in top]
        lb = [occ.addLine(pb[i], pb[(i + 1) % k]) for i in range(k)]
        lt = [occ.addLine(pt[i], pt[(i + 1) % k]) for i in range(k)]
        lv = [occ.addLine(pb[i], pt[i]) for i in range(k)]
        loops_b, loops_t, surfs = [occ.addCurveLoop(lb)], [occ.addCurveLoop(lt)], []
        sel = groups[f] if holes else np.zeros(0, np.int64)
        for hh in sel:
            c, r = h.center[hh] * MM, 0.5 * h.diameter[hh] * MM
            cb = occ.addCircle(*c, r, zAxis=list(n))
            ct = occ.addCircle(*(c + pan.thickness * MM * n), r, zAxis=list(n))
            loops_b.append(occ.addCurveLoop([cb]))
            loops_t.append(occ.addCurveLoop([ct]))
            bore = occ.addThruSections([occ.addWire([cb]), occ.addWire([ct])], makeSolid=False, makeRuled=True)
            surfs += [tag for dim, tag in bore if dim == 2]
        surfs += [occ.addPlaneSurface(loops_b), occ.addPlaneSurface(loops_t)]
        sew = bool(sel.size)
        for i in range(k):
            j = (i + 1) % k
            quad = np.array([bottom[i], bottom[j], top[j], top[i]])
            normal = np.cross(quad[2] - quad[0], quad[3] - quad[1])
            off = np.abs((quad - quad[0]) @ (normal / np.linalg.norm(normal)))
            loop = occ.addCurveLoop([lb[i], lv[j], -lt[i], -lv[i]])
            if off.max() <= 1e-9 * np.linalg.norm(quad[2] - quad[0]):
                surfs.append(occ.addPlaneSurface([loop]))
            else:  # twisted along averaged axes: a filling surface through the four edges
                surfs.append(occ.addSurfaceFilling(loop))
                sew = True
        out.append(occ.addVolume([occ.addSurfaceLoop(surfs, sewing=sew)]))
    return out


#: The six faces of a ply hexahedron (outer corners 0..3, inner 4..7): outer, inner, top,
#: end at v_j, bottom, end at v_i.
_PLY_FACES = ((0, 1, 2, 3), (4, 5, 6, 7), (0, 1, 5, 4), (1, 2, 6, 5), (2, 3, 7, 6), (3, 0, 4, 7))


def _occ_walls(occ, fab: Fabrication, holes: bool) -> list[int]:
    """Wall plies as B-rep hexahedra built face by face (no booleans).

    With ``holes``, every hole is a circular loop on the outer face (on the wall plane) and on
    the inner face, joined by a ruled bore square to them (pilot holes too, whose screws run
    obliquely: the DXF sheets give their centres on the outer face).
    """
    ply = fab.parts.plies
    h = ply.holes
    groups = h.grouped(ply.count)
    pts_all = ply.points * MM
    t = ply.thickness * MM
    out = []
    for m in range(ply.count):
        ids = [occ.addPoint(*q) for q in pts_all[m]]
        lines: dict[tuple[int, int], int] = {}

        def line(a, b):
            if (b, a) in lines:
                return -lines[(b, a)]
            if (a, b) not in lines:
                lines[(a, b)] = occ.addLine(ids[a], ids[b])
            return lines[(a, b)]

        loops = [[occ.addCurveLoop([line(f[k], f[(k + 1) % 4]) for k in range(4)])] for f in _PLY_FACES]
        surfs = []
        sel = groups[m] if holes else np.zeros(0, np.int64)
        n = ply.normal[m]
        for hh in sel:
            c, r = h.center[hh] * MM, 0.5 * h.diameter[hh] * MM
            co = occ.addCircle(*c, r, zAxis=list(n))
            ci = occ.addCircle(*(c + t * n), r, zAxis=list(n))
            loops[0].append(occ.addCurveLoop([co]))
            loops[1].append(occ.addCurveLoop([ci]))
            bore = occ.addThruSections([occ.addWire([co]), occ.addWire([ci])], makeSolid=False, makeRuled=True)
            surfs += [tag for dim, tag in bore if dim == 2]
        surfs += [occ.addPlaneSurface(lp) for lp in loops]
        out.append(occ.addVolume([occ.addSurfaceLoop(surfs, sewing=bool(sel.size))]))
    return out


def _occ_joints(occ, fab: Fabrication, holes: bool) -> list[int]:
    """Joints as B-rep solids built face by face (no booleans).

    With ``holes``, every aperture is a circular inner loop on its outer and inner lateral
    faces joined by a ruled (cylindrical) bore surface; the shell is sewn into a volume.
    """
    jo = fab.parts.joints
    h = jo.bores  # the fitted apertures (Joints.fitted)
    groups = h.grouped(jo.count)
    out = []
    for j in range(jo.count):
        pts, _ = jo.mesh(j)
        pts = pts * MM
        k = int(jo.sides[j])
        ids = [occ.addPoint(*x) for x in pts]
        A, P, QA, Q = ids[0], ids[1 : k + 1], ids[k + 1], ids[k + 2 :]
        lat_o = [occ.addLine(A, P[s]) for s in range(k)]
        base_o = [occ.addLine(P[s], P[(s + 1) % k]) for s in range(k)]
        lat_i = [occ.addLine(QA, Q[s]) for s in range(k)]
        base_i = [occ.addLine(Q[s], Q[(s + 1) % k]) for s in range(k)]
        sel = groups[j] if holes else np.zeros(0, np.int64)
        # each aperture belongs to the lateral face whose plane holds its centre
        face_of = jo.lateral_faces(j, h.center[sel])[1]
        surfs = []
        for s in range(k):
            s1 = (s + 1) % k
            loops_o = [occ.addCurveLoop([lat_o[s], base_o[s], -lat_o[s1]])]
            loops_i = [occ.addCurveLoop([lat_i[s], base_i[s], -lat_i[s1]])]
            for hh in sel[face_of == s]:
                c, a = h.center[hh] * MM, h.axis[hh]
                r, d = 0.5 * h.diameter[hh] * MM, h.depth[hh] * MM
                co = occ.addCircle(*c, r, zAxis=list(a))
                ci = occ.addCircle(*(c + a * d), r, zAxis=list(a))
                loops_o.append(occ.addCurveLoop([co]))
                loops_i.append(occ.addCurveLoop([ci]))
                bore = occ.addThruSections([occ.addWire([co]), occ.addWire([ci])], makeSolid=False, makeRuled=True)
                surfs += [t for dim, t in bore if dim == 2]
            surfs.append(occ.addPlaneSurface(loops_o))
            surfs.append(occ.addPlaneSurface(loops_i))
        surfs.append(occ.addPlaneSurface([occ.addCurveLoop(base_o), occ.addCurveLoop(base_i)]))
        out.append(occ.addVolume([occ.addSurfaceLoop(surfs, sewing=bool(sel.size))]))
    return out


@contextlib.contextmanager
def _quiet_stdout():
    """Silence C-level stdout (OpenCASCADE's STEP writer prints its statistics there)."""
    import os
    import sys

    sys.stdout.flush()
    fd = 1  # the process's standard output, whatever sys.stdout is now
    try:
        saved = os.dup(fd)
    except OSError:
        yield
        return
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, fd)
        yield
    finally:
        sys.stdout.flush()
        os.dup2(saved, fd)
        os.close(saved)
        os.close(devnull)


def write_step(fab: Fabrication, path: str | Path, *, holes: bool = False) -> dict:
    """Write the assembly as STEP (millimetres) through gmsh's OpenCASCADE kernel.

    One gmsh session (initialised and finalised by :func:`hexfem.fem.gmsh_session.gmsh_session`).
    With ``holes`` the panels and walls get their holes (circular inner loops of the extruded
    outlines) and the joints their apertures (circular loops and bores); this doubles time and
    size, and the DXF sheets and STL files always have them.

    Parameters
    ----------
    fab : Fabrication
    path : str or Path
    holes : bool

    Returns
    -------
    dict
        ``joint_volumes_m3`` and ``ply_volumes_m3`` (OpenCASCADE volumes of the joint and wall
        ply solids) and ``timings_s``.
    """
    from ..gmsh_session import gmsh_session

    path = Path(path)
    timings: dict[str, float] = {}
    with gmsh_session() as gmsh:
        occ = gmsh.model.occ
        t0 = time.perf_counter()
        joints = _occ_joints(occ, fab, holes)
        panels = _occ_panels(occ, fab, holes)
        walls = _occ_walls(occ, fab, holes)
        occ.synchronize()
        timings["step_build_s"] = time.perf_counter() - t0
        volumes = np.array([occ.getMass(3, v) for v in joints]) / MM**3
        ply_volumes = np.array([occ.getMass(3, v) for v in walls]) / MM**3
        t0 = time.perf_counter()
        with _quiet_stdout():
            gmsh.write(str(path))
        timings["step_write_s"] = time.perf_counter() - t0
    # the file's name only: the folder may be the temporary one of an atomic output
    log.info("STEP: %d panels, %d wall plies, %d joints -> %s", len(panels), len(walls), len(joints), path.name)
    return {"joint_volumes_m3": volumes, "ply_volumes_m3": ply_volumes, "timings_s": timings}
