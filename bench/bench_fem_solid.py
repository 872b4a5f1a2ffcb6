"""Solid model speed against error: TetP2 thin solids of plates and of the pavilion dome.

For each mesh: degrees of freedom, mesh / assembly / solve / post time and the error reached
against a closed form (hard simply supported square under pressure, Mindlin value
0.00406235 + 0.021051 (h/a)^2 in q a^4 / D), with the observed order and a Richardson
estimate from the r = 2 triples. Also: prism layers through the thickness at a/h = 10, a thin
plate (a/h = 100), linear tetrahedra (locking) on the same mesh, the vectorised block
assembly against scikit-fem's BilinearForm on one mesh, PARDISO against SuperLU on one
matrix (ratios in the same process), and the pavilion dome and a small dome with walls under
every edge (T-junctions tied) against the shell model.

Run: ``.venv/bin/python bench/bench_fem_solid.py`` (a few minutes on 2 cores);
``--quick`` for a smoke run.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from common import write_results  # noqa: E402

from hexfem.fem import Loads, Structure, parse_support  # noqa: E402
from hexfem.fem.cases import WC_SS, WC_SS_SHEAR, planar_dome, square, with_edge_walls  # noqa: E402
from hexfem.fem.solid import assemble_elasticity, solve_solid  # noqa: E402
from hexfem.files import to_jsonable  # noqa: E402
from hexfem.materials import Material, get_material  # noqa: E402

NU = 0.3
MAT = Material("bench", 200e9, NU, 7800.0, 250e6)
Q = 1000.0


def mindlin_ss(h_over_a):
    return WC_SS + WC_SS_SHEAR * h_over_a**2


def _order(f):
    """Observed order from three values of a ratio-2 sequence (coarse to fine), Richardson."""
    f1, f2, f3 = f[-3:]
    p = float(np.log(abs((f2 - f1) / (f3 - f2))) / np.log(2.0))
    return p, float(f3 + (f3 - f2) / (2**p - 1))


def ss_plate(h, sizes, *, layers=1, order=2, label=""):
    a = 1.0
    D = MAT.E * h**3 / (12 * (1 - NU**2))
    ref = mindlin_ss(h / a)
    mesh = square(a)
    st = Structure.panels(mesh, thickness=h, material=MAT)
    sup = parse_support(mesh, "boundary")
    rows = []
    for s in sizes:
        t0 = time.perf_counter()
        res = solve_solid(st, sup, Loads(self_weight=False, pressure=Q), mesh_size=s, layers=layers, order=order)
        wall = time.perf_counter() - t0
        _, d = res.displacement_at([[a / 2, a / 2, 0.0]])
        w = -d[0, 2] * D / (Q * a**4)
        rows.append({
            "mesh_size_m": s, "mesh_size_over_h": s / h, "layers": layers, "order": order,
            "dofs": res.dofs, "elements": res.elements,
            **{f"{k}_s": v for k, v in res.timings.items()}, "total_s": wall,
            "solver": res.solver["name"], "backward_error": res.solver["backward_error"],
            "w_coefficient": float(w), "relative_error": float(w / ref - 1),
            "equilibrium_error": res.equilibrium_error,
        })
        print(f"  {label} a/h={a / h:g} size={s:.4f} (={s / h:.2g} h) L={layers} P{order}  dofs={res.dofs:7d}"
              f"  assemble {res.timings['assemble']:6.2f} s  solve {res.timings['solve']:6.2f} s"
              f"  error {100 * (w / ref - 1):+.3f} %  eq {res.equilibrium_error:.1e}")
    base = rows[0]
    for r in rows:
        r["assemble_ratio_to_coarsest"] = r["assemble_s"] / max(base["assemble_s"], 1e-9)
        r["solve_ratio_to_coarsest"] = r["solve_s"] / max(base["solve_s"], 1e-9)
    out = {"a_over_h": a / h, "reference_w_coefficient": ref, "rows": rows}
    w = [r["w_coefficient"] for r in rows]
    sizes = np.asarray(sizes, float)
    triples = [i for i in range(len(sizes) - 2)
               if np.isclose(sizes[i] / sizes[i + 1], 2) and np.isclose(sizes[i + 1] / sizes[i + 2], 2)]
    out["convergence"] = []
    for i in triples:
        p, rich = _order(w[i:i + 3])
        out["convergence"].append({"sizes_m": sizes[i:i + 3].tolist(), "observed_order": p,
                                   "richardson_w_coefficient": rich,
                                   "richardson_relative_error": rich / ref - 1})
    return out


def assembly_vs_skfem(h=0.05, size=0.025):
    """The block assembly against scikit-fem's BilinearForm (same mesh, same quadrature)."""
    from skfem import Basis, BilinearForm, ElementTetP2, ElementVector, MeshTet
    from skfem.helpers import ddot, sym_grad, trace

    from hexfem.fem.solid_mesh import thin_solid_mesh

    mesh = square()
    solid = thin_solid_mesh(mesh, np.full(1, h), mesh_size=size)
    m = MeshTet(np.ascontiguousarray(solid.points.T), np.ascontiguousarray(solid.tets.T))
    lam = MAT.E * NU / ((1 + NU) * (1 - 2 * NU))
    mu = MAT.E / (2 * (1 + NU))
    sb = Basis(m, ElementTetP2(), intorder=2)
    n_el = m.t.shape[1]
    t0 = time.perf_counter()
    K1 = assemble_elasticity(sb, np.full(n_el, lam), np.full(n_el, mu))
    t_block = time.perf_counter() - t0

    @BilinearForm
    def elasticity(u, v, w):
        eu, ev = sym_grad(u), sym_grad(v)
        return lam * trace(eu) * trace(ev) + 2.0 * mu * ddot(eu, ev)

    t0 = time.perf_counter()
    vb = Basis(m, ElementVector(ElementTetP2()), intorder=2)
    K2 = elasticity.assemble(vb).tocsr()
    t_skfem = time.perf_counter() - t0
    diff = float(abs(K1 - K2).max() / abs(K2).max())
    print(f"  assembly {3 * sb.N} dofs: block {t_block:.2f} s, skfem BilinearForm {t_skfem:.2f} s"
          f" (x{t_skfem / t_block:.1f}), max difference {diff:.1e}")
    return {"dofs": 3 * sb.N, "elements": n_el, "block_s": t_block, "skfem_bilinear_form_s": t_skfem,
            "speedup": t_skfem / t_block, "dofs_per_s_block": 3 * sb.N / t_block,
            "dofs_per_s_skfem": 3 * sb.N / t_skfem, "max_relative_difference": diff}


def solvers(h=0.05, size=0.035):
    """PARDISO (Cholesky) against SuperLU on the same free-free matrix (through hexfem.linalg)."""
    import hexfem.fem.solid as solid_mod
    from hexfem import linalg

    captured = {}
    orig = solid_mod._solve_spd

    def spy(a, b, residual=None, **kw):
        captured["a"], captured["b"] = a, b
        return orig(a, b, residual, **kw)

    solid_mod._solve_spd = spy
    try:
        mesh = square()
        st = Structure.panels(mesh, thickness=h, material=MAT)
        solve_solid(st, parse_support(mesh, "boundary"), Loads(self_weight=False, pressure=Q), mesh_size=size)
    finally:
        solid_mod._solve_spd = orig
    a, b = captured["a"], captured["b"]
    rows = []
    methods = (("pardiso-cholesky", "pardiso"),) if linalg.pardiso_available() else ()
    for label, method in methods + (("scipy-superlu", "splu"),):
        t0 = time.perf_counter()
        with linalg.factorize(a, method=method) as factor:
            x = factor.solve(b)
        rows.append({"solver": label, "time_s": time.perf_counter() - t0,
                     "relative_residual": float(np.linalg.norm(a @ x - b) / np.linalg.norm(b))})
    for r in rows:
        r["time_ratio_to_first"] = r["time_s"] / rows[0]["time_s"]
        print(f"  solver {r['solver']:16s} {a.shape[0]} dofs  {r['time_s']:.2f} s"
              f"  (x{r['time_ratio_to_first']:.1f})  residual {r['relative_residual']:.1e}")
    return {"free_dofs": int(a.shape[0]), "rows": rows}


def pavilion(sizes, *, with_shell=True):
    net, mesh = planar_dome(12)
    st = Structure.panels(mesh, thickness=0.012, material=get_material("plywood"))
    sup = parse_support(mesh, "corners:pinned", corners=net.corner_vertices)
    rows = []
    for s in sizes:
        t0 = time.perf_counter()
        res = solve_solid(st, [sup], Loads(), mesh_size=s)
        row = {"mesh_size_m": s, "dofs": res.dofs, "elements": res.elements,
               **{f"{k}_s": v for k, v in res.timings.items()}, "total_s": time.perf_counter() - t0,
               "max_displacement_m": res.max_displacement, "max_von_mises_pa": res.von_mises_max,
               "equilibrium_error": res.equilibrium_error}
        if with_shell:
            from hexfem.fem.shell import solve_shell

            sh = solve_shell(st, [sup], Loads(), mesh_size=s)
            row.update({"shell_dofs": sh.dofs, "shell_max_displacement_m": sh.max_displacement,
                        "shell_max_von_mises_pa": sh.von_mises_max,
                        "solid_over_shell_displacement": res.max_displacement / sh.max_displacement})
        rows.append(row)
        print(f"  pavilion size={s:.3f}  dofs={res.dofs:7d}  total {row['total_s']:6.1f} s"
              f"  max|u| {1e3 * res.max_displacement:.4f} mm"
              + (f" (shell {1e3 * row['shell_max_displacement_m']:.4f} mm)" if with_shell else "")
              + f"  eq {res.equilibrium_error:.1e}")
    f = [r["max_displacement_m"] for r in rows]
    for r in rows:
        r["change_to_finest"] = r["max_displacement_m"] / f[-1] - 1
    return {"structure": "hexagon_net(12), side 6 m, rise 1.5 m (planar tangent-plane dome), 12 mm plywood, "
                         "self-weight, corners pinned", "rows": rows}


def dome_with_walls(sizes, *, with_shell=True):
    """hexagon_net(6), side 2 m: 12 mm panels on 8 mm x 60 mm walls under every edge."""
    net, mesh = planar_dome(6, side=2.0, rise=0.4)
    wm, kind = with_edge_walls(mesh, 0.06)
    ply = get_material("plywood")
    st = Structure(wm, np.where(kind == 0, 0.012, 0.008), 0, (ply,), kind)
    sup = parse_support(wm, "corners:pinned", corners=net.corner_vertices)
    rows = []
    for s in sizes:
        t0 = time.perf_counter()
        res = solve_solid(st, [sup], Loads(), mesh_size=s)
        row = {"mesh_size_m": s, "dofs": res.dofs, **{f"{k}_s": v for k, v in res.timings.items()},
               "total_s": time.perf_counter() - t0, "max_displacement_m": res.max_displacement,
               "tied_nodes": res.solver["tied_nodes"], "equilibrium_error": res.equilibrium_error}
        if with_shell:
            from hexfem.fem.shell import solve_shell

            sh = solve_shell(st, [sup], Loads(), mesh_size=s)
            row.update({"shell_dofs": sh.dofs, "shell_max_displacement_m": sh.max_displacement,
                        "solid_over_shell_displacement": res.max_displacement / sh.max_displacement})
        rows.append(row)
        print(f"  dome+walls size={s:.3f}  dofs={res.dofs:7d}  total {row['total_s']:6.1f} s"
              f"  max|u| {1e3 * res.max_displacement:.5f} mm"
              + (f" (shell {1e3 * row['shell_max_displacement_m']:.5f} mm)" if with_shell else "")
              + f"  eq {res.equilibrium_error:.1e}")
    return {"structure": "hexagon_net(6), side 2 m, rise 0.4 m, 12 mm plywood panels, 8 mm x 60 mm planar "
                         "walls under every edge (T-junctions tied), self-weight, corners pinned", "rows": rows}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="small meshes only (smoke run)")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    if args.quick:
        seq, thick_sizes, thin_sizes, pav, walls = (0.2, 0.1, 0.05), (0.1,), (0.04,), (0.2,), (0.06,)
        asm_size, sol_size = 0.05, 0.05
    else:
        seq, thick_sizes, thin_sizes, pav = (0.2, 0.1, 0.05, 0.025), (0.1, 0.05), (0.03, 0.02), (0.2, 0.1, 0.07)
        walls = (0.04, 0.02)
        asm_size, sol_size = 0.025, 0.035
    print("SS plate a/h = 20, one prism layer, in-plane size 4h .. h/2")
    ah20 = ss_plate(0.05, seq, label="P2")
    print("SS plate a/h = 10, layers through the thickness")
    layers = {f"layers_{L}": ss_plate(0.1, thick_sizes, layers=L, label="P2") for L in (1, 2, 3)}
    print("SS plate a/h = 100 (thin), size 3h and 2h")
    thin = ss_plate(0.01, thin_sizes, label="P2")
    print("linear tetrahedra (TetP1, 2 layers) on the a/h = 20 meshes: locking")
    p1 = ss_plate(0.05, seq[:3], layers=2, order=1, label="P1")
    print("assembly")
    asm = assembly_vs_skfem(size=asm_size)
    print("solvers")
    sol = solvers(size=sol_size)
    print("pavilion")
    pv = pavilion(pav)
    print("dome with walls")
    dw = dome_with_walls(walls)
    write_results("fem_solid", to_jsonable({
        "element": "TetP2 (scikit-fem), prisms through the thickness split into 3 tets, 4-point quadrature",
        "total_time_s": time.perf_counter() - t0,
        "ss_plate_a_over_h_20": ah20,
        "ss_plate_a_over_h_10_layers": layers,
        "ss_plate_a_over_h_100": thin,
        "tetp1_locking_a_over_h_20": p1,
        "assembly": asm,
        "solvers": sol,
        "pavilion": pv,
        "dome_with_walls": dw,
    }))


if __name__ == "__main__":
    main()
