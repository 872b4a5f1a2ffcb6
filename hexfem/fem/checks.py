"""Design stress checks of shells: wood-based panels in bending, tension, compression and shear.

A timber engineer checks a plywood panel's membrane and bending stresses against their own
strengths (EN 1995-1-1), not a von Mises stress. From the shell's stresses on the top and
bottom surfaces, per part and node (patch-recovered from the element centres):

* in-plane (membrane) stress sigma_N = (top + bottom) / 2, principal n1 >= n2, its largest
  shear tau = (n1 - n2) / 2;
* bending stress sigma_M = (top - bottom) / 2 (= 6 M / t^2), its largest principal |m|;
* utilisations u_t = max(n1, 0) / f_t,d, u_c = max(-n2, 0) / f_c,d, u_m = |m| / f_m,d,
  u_v = tau / f_v,d and the interaction of EN 1995-1-1 (6.17) / (6.19) with k_m = 1:
  u = max(u_t + u_m, u_c^2 + u_m, u_v).

Taking the principal values regardless of the grain directions (which the model does not
know) and the lower of the two directions' strengths is conservative. Parts whose material
has no panel strengths (isotropic: steel, printed joints) are checked by von Mises against
their ``strength``. Design strengths f_d = k_mod f_k / gamma_M with k_mod of the combination's
shortest load duration (EN 1995-1-1 3.1.3(2)).

The check's value is the largest utilisation outside the discs around the singular points
(:mod:`hexfem.fem.accuracy`: point supports, support ends, re-entrant corners, point loads),
sampled like the accuracy estimate's stress (:func:`hexfem.fem.accuracy.measures.max_outside`);
the peak inside them grows with every refinement and is reported as such, not checked.
"""

from __future__ import annotations

import numpy as np

from .meshing import part_frames
from .recovery import patch_recovery

__all__ = ["COMPONENTS", "design_fields", "design_check"]

#: Utilisation fields (point data of a combination's result) and what they check.
COMPONENTS = {
    "utilisation_tension": "in-plane tension",
    "utilisation_compression": "in-plane compression",
    "utilisation_shear": "panel shear",
    "utilisation_bending": "bending",
    "utilisation": "combined (EN 1995-1-1 (6.17)/(6.19); von Mises for isotropic parts)",
}


def _principal(s):
    c = 0.5 * (s[..., 0] + s[..., 1])
    r = np.hypot(0.5 * (s[..., 0] - s[..., 1]), s[..., 2])
    return c + r, c - r


def design_fields(op, st: dict, *, duration: str) -> dict:
    """Nodal design-check fields of one state of the shell model ``op``.

    Parameters
    ----------
    op : ShellOperator
    st : dict
        ``op.surface_stresses(u)``.
    duration : str
        Load-duration class (sets k_mod of panel materials).

    Returns
    -------
    dict of (P,) arrays
        The :data:`COMPONENTS` utilisations and 'bending_stress_pa', 'inplane_tension_pa',
        'inplane_compression_pa', 'inplane_shear_pa' (each the largest over the parts at a node).
    """
    structure = op.structure
    frames = part_frames(structure.mesh)
    X = op.surface.nodes[op.conn]
    centre = X.mean(axis=1)[:, None, :]
    both = np.concatenate([st["top_centre"], st["bottom_centre"]], axis=1)[:, None, :]
    node, part, rec = patch_recovery(op.conn, op.part, frames, op.surface.nodes, centre, both)
    top, bot = rec[:, :3], rec[:, 3:]
    sn = 0.5 * (top + bot)
    sm = 0.5 * (top - bot)
    n1, n2 = _principal(sn)
    m1, m2 = _principal(sm)
    tension = np.maximum(n1, 0.0)
    compression = np.maximum(-n2, 0.0)
    shear = 0.5 * (n1 - n2)
    bending = np.maximum(np.abs(m1), np.abs(m2))
    mats = structure.materials
    mat = structure.material[part]
    f = np.zeros((len(mats), 4))
    iso = np.zeros(len(mats), dtype=bool)
    for i, m in enumerate(mats):
        panel = getattr(m, "panel", None)
        if panel is None:
            iso[i] = True
            f[i] = m.strength
        else:
            d = panel.design(duration)
            f[i] = [d["f_t_d"], d["f_c_d"], d["f_v_d"], d["f_m_d"]]
    ft, fc, fv, fm = f[mat].T
    u_t, u_c, u_v, u_m = tension / ft, compression / fc, shear / fv, bending / fm
    combined = np.maximum(np.maximum(u_t + u_m, u_c**2 + u_m), u_v)
    vm = np.maximum(*(np.sqrt(np.maximum(s[:, 0] ** 2 - s[:, 0] * s[:, 1] + s[:, 1] ** 2 + 3 * s[:, 2] ** 2, 0))
                      for s in (top, bot)))
    isom = iso[mat]
    combined = np.where(isom, vm / f[mat, 0], combined)
    for arr in (u_t, u_c, u_v, u_m):
        arr[isom] = 0.0
    P = op.n_nodes
    out = {}
    for name, val in (("utilisation_tension", u_t), ("utilisation_compression", u_c), ("utilisation_shear", u_v),
                      ("utilisation_bending", u_m), ("utilisation", combined), ("bending_stress_pa", bending),
                      ("inplane_tension_pa", tension), ("inplane_compression_pa", compression),
                      ("inplane_shear_pa", shear)):
        field = np.zeros(P)
        np.maximum.at(field, node, val)
        out[name] = field
    return out


def design_check(result, singular) -> dict:
    """The design check of one combination's result on the quantity that converges.

    Parameters
    ----------
    result : FemResult
        With the point data of :func:`design_fields`.
    singular : SingularSet
        The discs left out (their radius and centres).

    Returns
    -------
    dict
        'utilisation' (the largest combined utilisation outside the discs: the checked value),
        'at_m', 'components' (each component's largest outside the discs), 'stresses_pa'
        (the largest bending and in-plane stresses outside the discs), 'singular_peak'
        (the largest combined utilisation anywhere, inside the discs: not checked, it grows with
        refinement) with 'singular_peak_at_m', 'excluded_radius_m'.
    """
    from .accuracy.measures import max_outside

    pd = result.point_data
    u, at, _ = max_outside(result, singular, pd["utilisation"])
    comps = {k: float(max_outside(result, singular, pd[k])[0]) for k in COMPONENTS if k != "utilisation"}
    stresses = {k: float(max_outside(result, singular, pd[k])[0])
                for k in ("bending_stress_pa", "inplane_tension_pa", "inplane_compression_pa", "inplane_shear_pa")}
    peak = int(np.argmax(pd["utilisation"]))
    return {
        "utilisation": float(u),
        "at_m": np.asarray(at).tolist(),
        "components": comps,
        "stresses_pa": stresses,
        "singular_peak": float(pd["utilisation"][peak]),
        "singular_peak_at_m": np.asarray(result.points[peak]).tolist(),
        "excluded_radius_m": float(singular.radius),
        "excluded_points": int(len(singular.points)),
    }
