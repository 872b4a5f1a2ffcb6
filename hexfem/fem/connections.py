"""Connection capacities and checks: bolts between bolted wall pairs, screws of the printed joints.

Capacities (each with its source; values that are not table values are labelled assumptions):

* **Bolt (steel), EN 1993-1-8 Table 3.4**: shear per shear plane through the thread
  F_v,Rd = alpha_v f_ub A_s / gamma_M2 (alpha_v = 0.6 for classes 4.6, 5.6, 8.8; 0.5 for
  10.9), tension F_t,Rd = k2 f_ub A_s / gamma_M2 (k2 = 0.9), combined
  F_v,Ed / F_v,Rd + F_t,Ed / (1.4 F_t,Rd) <= 1; gamma_M2 = 1.25 (Table 2.1, recommended);
  f_yb, f_ub of the property classes from Table 3.1; the stress area A_s from ISO 898-1.
* **Plywood around the bolt, EN 1995-1-1**: the two plies of a wall pair (t_1 = t_2 = t_w) on
  one bolt in single shear, the Johansen modes (8.6) a-f with the embedment strength of
  plywood (8.20) f_h,k = 0.11 (1 - 0.01 d) rho_k [N/mm2, d in mm], the same in every
  direction (8.5.1.3), and the bolt's yield moment (8.30) M_y,Rk = 0.3 f_u,k d^2.6 [N mm];
  the rope effect is taken as zero (conservative). Axially: the washer's bearing
  3 f_c,90,k A_washer (8.5.2(2)) with washers of outside diameter 3 d, the least EN 1995-1-1
  10.4.3(2) allows under the head and nut of a bolt in timber (thickness at least 0.3 d; the
  plain ISO 7089 washers of 2 d do not meet it). Design values k_mod R_k / gamma_M,
  gamma_M = 1.3 for connections (Table 2.3), k_mod of plywood by service class and the
  combination's shortest load duration (Table 3.1). Lateral and axial together by the
  quadratic interaction (8.28) (EN 1995-1-1 gives it for nails and screws, 8.3.3 / 8.7.3:
  taken here for bolts, an assumption).
* **Printed PETG joint around a screw**: bearing F / (d t_j) against f_b,d = f_b,k / gamma_M
  with f_b,k = 25 MPa, the lower end of the tensile strength of FDM-printed PETG across its
  layers (25-38 MPa; 44-56 MPa along them; additive.tools/materials/petg, as-built FDM
  values), gamma_M = 2.0: **both assumptions** (no code covers printed polymers; the factor
  is meant to cover print variability, creep and temperature, which are not checked).

The characteristic density of the plywood, rho_k = 460 kg/m3, and its flatwise compression
strength f_c,90,k = 2.5 MPa are **assumptions** too (rho_k: the mean 550 kg/m3 of
:data:`hexfem.materials.MATERIALS` ``plywood`` over 1.2, the ratio rho_mean / rho_k of EN 338
C24, 420 / 350; f_c,90,k: the EN 338 C24 value, taken as a lower bound for plywood loaded
flatwise), until the product's declaration (EN 13986) replaces them.

The bolt group of a wall pair (:func:`bolt_forces`) takes the force and moment across the
bolt line (:mod:`hexfem.fem.joints`) as an elastic group: in-plane shear and torsion shared by
the bolts by their polar moment; across the plies, the moment about the line of bolts (which
bolts in one row cannot take alone) by the bolts in tension and contact of the plies at the
wall edge on the compressed side; the moment about the axis across the row elastically, the
bolts on the compressed side counted at zero (conservative); friction from the clamping
force is not counted.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InputError

__all__ = ["BOLT_CLASSES", "BOLT_SIZES", "BoltCapacity", "JointCapacity", "PlywoodConnection", "PLYWOOD_CONNECTION",
           "PETG_BEARING", "bolt_capacity", "bolt_size_for_hole", "johansen_single_shear", "plywood_embedment",
           "bolt_forces", "screw_forces", "GAMMA_M2", "GAMMA_M_CONNECTION"]

#: EN 1993-1-8 Table 2.1: partial factor of bolts in shear and tension (recommended).
GAMMA_M2 = 1.25
#: EN 1995-1-1 Table 2.3: partial factor of timber connections.
GAMMA_M_CONNECTION = 1.3
#: EN 1993-1-8 Table 3.1 (f_yb, f_ub in Pa) and Table 3.4 (alpha_v, shear plane through the thread).
BOLT_CLASSES = {
    "4.6": {"f_yb": 240e6, "f_ub": 400e6, "alpha_v": 0.6},
    "5.6": {"f_yb": 300e6, "f_ub": 500e6, "alpha_v": 0.6},
    "8.8": {"f_yb": 640e6, "f_ub": 800e6, "alpha_v": 0.6},
    "10.9": {"f_yb": 900e6, "f_ub": 1000e6, "alpha_v": 0.5},
}
#: EN 1995-1-1 10.4.3(2): washers under the head and nut of a bolt in timber have a diameter (or
#: side) of at least 3 d and a thickness of at least 0.3 d.
WASHER_DIAMETER_FACTOR = 3.0
#: Metric coarse bolts: nominal d, stress area A_s (ISO 898-1 Table 4), the fine clearance hole
#: (ISO 273) and the outside diameter of the washer (3 d, EN 1995-1-1 10.4.3(2)), all in m / m2.
BOLT_SIZES = {
    size: {"d": d, "A_s": a_s, "clearance": clearance, "washer": WASHER_DIAMETER_FACTOR * d}
    for size, d, a_s, clearance in (("M5", 0.005, 14.2e-6, 0.0053), ("M6", 0.006, 20.1e-6, 0.0064),
                                    ("M8", 0.008, 36.6e-6, 0.0084), ("M10", 0.010, 58.0e-6, 0.0105),
                                    ("M12", 0.012, 84.3e-6, 0.013))
}


@dataclass(frozen=True)
class PlywoodConnection:
    """What EN 1995-1-1's connection rules need of a plywood: rho_k [kg/m3], f_c,90,k [Pa], with the source."""

    rho_k: float
    f_c90_k: float
    source: str


PLYWOOD_CONNECTION = PlywoodConnection(
    rho_k=460.0, f_c90_k=2.5e6,
    source="assumptions: rho_k = 550 / 1.2 kg/m3 (mean density over the C24 ratio rho_mean / rho_k of EN 338, "
           "420 / 350), f_c,90,k = 2.5 MPa (EN 338 C24, a lower bound for plywood loaded flatwise); to be replaced "
           "by the product's declaration of performance (EN 13986)")

#: Printed PETG around a screw: characteristic bearing strength [Pa], partial factor, source.
PETG_BEARING = {
    "f_b_k": 25e6, "gamma_m": 2.0,
    "source": "assumption: the lower end of the tensile strength of FDM-printed PETG across its layers (25-38 MPa; "
              "44-56 MPa along them; additive.tools/materials/petg, as-built values), gamma_M = 2.0 assumed for "
              "print variability, creep and temperature (no code covers printed polymers)",
}


def bolt_size_for_hole(hole_diameter: float) -> str:
    """The largest metric bolt whose fine clearance hole (ISO 273) fits in ``hole_diameter`` m."""
    fits = [k for k, v in BOLT_SIZES.items() if v["clearance"] <= hole_diameter + 1e-12]
    if not fits:
        raise InputError(f"hole_diameter={hole_diameter!r} m is too small for any bolt of "
                         f"{', '.join(BOLT_SIZES)} (M5 needs 5.3 mm)")
    return max(fits, key=lambda k: BOLT_SIZES[k]["d"])


def plywood_embedment(d: float, rho_k: float) -> float:
    """f_h,k of plywood in Pa for a bolt of diameter d m, EN 1995-1-1 (8.20)."""
    return 0.11 * (1.0 - 0.01 * d * 1e3) * rho_k * 1e6


def johansen_single_shear(f_h1: float, f_h2: float, t1: float, t2: float, d: float, m_y: float) -> dict:
    """The six failure modes (N) of a timber-to-timber fastener in single shear, EN 1995-1-1 (8.6), no rope effect.

    f_h1, f_h2 in Pa; t1, t2, d in m; m_y (yield moment) in N m.
    """
    b = f_h2 / f_h1
    r = t2 / t1
    a = f_h1 * t1 * d
    return {
        "a": a,
        "b": f_h2 * t2 * d,
        "c": a / (1 + b) * (np.sqrt(b + 2 * b**2 * (1 + r + r**2) + b**3 * r**2) - b * (1 + r)),
        "d": 1.05 * a / (2 + b) * (np.sqrt(2 * b * (1 + b) + 4 * b * (2 + b) * m_y / (f_h1 * d * t1**2)) - b),
        "e": 1.05 * f_h1 * t2 * d / (1 + 2 * b)
        * (np.sqrt(2 * b**2 * (1 + b) + 4 * b * (1 + 2 * b) * m_y / (f_h1 * d * t2**2)) - b),
        "f": 1.15 * np.sqrt(2 * b / (1 + b)) * np.sqrt(2 * m_y * f_h1 * d),
    }


@dataclass(frozen=True)
class BoltCapacity:
    """Design resistances of one bolt of a bolted wall pair (N), for one load duration."""

    size: str
    property_class: str
    f_v_rd: float  # steel, one shear plane (EN 1993-1-8)
    f_t_rd: float  # steel, tension (EN 1993-1-8)
    f_lat_rd: float  # plywood pair, lateral (EN 1995-1-1 Johansen, governing mode)
    f_ax_rd: float  # plywood, axial: washer bearing (EN 1995-1-1 8.5.2)
    mode: str  # governing Johansen mode
    k_mod: float
    modes_rk: dict
    f_h_k: float  # plywood embedment strength (Pa)

    def to_dict(self) -> dict:
        return {"size": self.size, "property_class": self.property_class, "f_v_rd_n": self.f_v_rd,
                "f_t_rd_n": self.f_t_rd, "f_lat_rd_n": self.f_lat_rd, "f_ax_rd_n": self.f_ax_rd,
                "johansen_mode": self.mode, "k_mod": self.k_mod,
                "johansen_rk_n": {k: float(v) for k, v in self.modes_rk.items()}, "f_h_k_pa": self.f_h_k}

    def utilisation(self, shear: np.ndarray, tension: np.ndarray) -> dict:
        """Per bolt: every check's utilisation and the governing one ('bolt')."""
        shear, tension = np.asarray(shear, float), np.asarray(tension, float)
        u = {
            "steel_shear": shear / self.f_v_rd,
            "steel_tension": tension / self.f_t_rd,
            "steel_combined": shear / self.f_v_rd + tension / (1.4 * self.f_t_rd),
            "plywood_lateral": shear / self.f_lat_rd,
            "plywood_axial": tension / self.f_ax_rd,
        }
        u["plywood_combined"] = np.sqrt(u["plywood_lateral"] ** 2 + u["plywood_axial"] ** 2)
        u["bolt"] = np.max(np.stack(list(u.values())), axis=0)
        return u


def bolt_capacity(*, hole_diameter: float, ply_thickness: float, k_mod: float, property_class: str = "8.8",
                  plywood: PlywoodConnection = PLYWOOD_CONNECTION) -> BoltCapacity:
    """Design resistances of the bolt of a wall pair (two plies of ``ply_thickness`` m in single shear)."""
    if property_class not in BOLT_CLASSES:
        raise InputError(f"bolt property class {property_class!r} is not allowed; use one of {', '.join(BOLT_CLASSES)}")
    if not (np.isfinite(ply_thickness) and ply_thickness > 0):
        raise InputError(f"ply_thickness={ply_thickness!r} must be a positive length in m")
    size = bolt_size_for_hole(hole_diameter)
    b, c = BOLT_SIZES[size], BOLT_CLASSES[property_class]
    f_v = c["alpha_v"] * c["f_ub"] * b["A_s"] / GAMMA_M2
    f_t = 0.9 * c["f_ub"] * b["A_s"] / GAMMA_M2
    f_h = plywood_embedment(b["d"], plywood.rho_k)
    m_y = 0.3 * (c["f_ub"] * 1e-6) * (b["d"] * 1e3) ** 2.6 * 1e-3  # (8.30) in N mm -> N m
    modes = johansen_single_shear(f_h, f_h, ply_thickness, ply_thickness, b["d"], m_y)
    mode = min(modes, key=modes.get)
    washer = 0.25 * np.pi * (b["washer"] ** 2 - hole_diameter**2)
    f_ax_k = 3.0 * plywood.f_c90_k * washer
    return BoltCapacity(size=size, property_class=property_class, f_v_rd=f_v, f_t_rd=f_t,
                        f_lat_rd=k_mod * modes[mode] / GAMMA_M_CONNECTION,
                        f_ax_rd=min(k_mod * f_ax_k / GAMMA_M_CONNECTION, f_t), mode=mode, k_mod=k_mod,
                        modes_rk=modes, f_h_k=f_h)


@dataclass(frozen=True)
class JointCapacity:
    """Design bearing resistance of the printed joint around one screw (N)."""

    f_b_rd: float
    screw_diameter: float
    thickness: float

    def to_dict(self) -> dict:
        return {"f_b_rd_n": self.f_b_rd, "screw_diameter_m": self.screw_diameter, "joint_thickness_m": self.thickness,
                "f_b_k_pa": PETG_BEARING["f_b_k"], "gamma_m": PETG_BEARING["gamma_m"], "source": PETG_BEARING["source"]}

    @staticmethod
    def of(screw_diameter: float, thickness: float) -> "JointCapacity":
        f = PETG_BEARING["f_b_k"] / PETG_BEARING["gamma_m"]
        return JointCapacity(f * screw_diameter * thickness, screw_diameter, thickness)


# ---------------------------------------------------------------------- bolt and screw groups
def bolt_forces(force, moment, bolts, *, along, toward_a, top_z: float, bottom_z: float) -> tuple[np.ndarray, np.ndarray]:
    """Shear and tension (N) of every bolt of one bolt line (module docstring: the group model).

    Parameters
    ----------
    force, moment : (3,)
        On box A from box B across the line (N), moment about the bolts' centre (N m).
    bolts : (n, 3)
        Bolt positions (their centre is the point the moment is taken about).
    along, toward_a : (3,)
        Unit vectors: along the line, and normal to the plies pointing to box A's side.
    top_z, bottom_z : float
        Signed distances (m) of the wall's two long edges from the bolts' centre, along
        ``toward_a x along`` (the in-plane direction across the line). The bolts may lie a
        little off their row (a tapered wall); the moment about the row then takes the lever
        of the bolt furthest from the compressed edge.
    """
    bolts = np.asarray(bolts, float).reshape(-1, 3)
    n = len(bolts)
    if n == 0:
        raise InputError("a bolt line without bolts cannot carry its forces")
    s_hat = np.asarray(along, float)
    n_hat = np.asarray(toward_a, float)
    z_hat = np.cross(n_hat, s_hat)
    c = bolts.mean(axis=0)
    s = (bolts - c) @ s_hat
    z = (bolts - c) @ z_hat
    spread = float(np.max(np.abs(z), initial=0.0))
    if spread > 0.5 * min(abs(top_z), abs(bottom_z)):
        # a wall's bolts sit edge_distance below its top: on a tapered wall (axes not parallel)
        # a little off one line, but always much closer to it than to the wall's edges
        raise InputError("the bolts of a wall pair must lie in one row along its edge (closer to the row "
                         "than to the wall's edges)")
    F, M = np.asarray(force, float), np.asarray(moment, float)
    fs, fz, fn = F @ s_hat, F @ z_hat, F @ n_hat
    ms, mz, mn = M @ s_hat, M @ z_hat, M @ n_hat
    polar = float(np.sum(s**2 + z**2))
    vs = fs / n - (mn * z / polar if polar > 0 else 0.0)
    vz = fz / n + (mn * s / polar if polar > 0 else 0.0)
    if polar == 0 and abs(mn) > 0:
        raise InputError("one bolt cannot carry a moment about its own axis")
    shear = np.hypot(vs, vz)
    # across the plies: the moment about the row by contact at the edge on its side (lever z_c)
    z_c = top_z if np.sign(top_z) == np.sign(ms) else bottom_z
    contact = abs(ms) / (abs(z_c) - spread) if ms != 0 else 0.0  # the lever of the bolt furthest from the edge
    total = max(0.0, contact - fn)  # fn > 0 presses A onto B
    sum_s2 = float(np.sum(s**2))
    tension = total / n + (abs(mz) * np.abs(s) / sum_s2 if sum_s2 > 0 else 0.0)
    if sum_s2 == 0 and abs(mz) > 0:
        tension = tension + abs(mz) / min(abs(top_z), abs(bottom_z))  # one bolt: contact at the nearer edge
    return shear, tension


#: A screw group takes a moment about an axis only where its lever about it is at least this
#: fraction of its largest (eigenvalues of the group's polar tensor): screws on (or nearly on) one
#: line leave the moment about that line to cup bearing (:func:`screw_forces`).
WEAK_AXIS_RATIO = 1e-2


def screw_forces(force, moment, screws, centre, *, axis=None, face=None) -> tuple[np.ndarray, dict]:
    """Forces (n, 3) on the screws of a box at its joint, and how the moment they cannot take as a
    group is carried.

    ``force`` and ``moment`` (about ``centre``) are what the box passes into the joint. The screws
    act as a rigid elastic group: each takes F / n plus omega x r_i (r_i from the group's centre,
    omega = J^-1 M with J = sum(|r|^2 I - r r^T)), over the axes about which the group has a lever
    (eigenvalues of J at least ``WEAK_AXIS_RATIO`` of the largest). About the others (the line
    through two screws; every axis for one screw) the moment goes to **cup bearing**: the box's face
    presses on the joint's face at its far corner and the screws pull, a couple of lever z (the
    distance in the face from the line through the screws' centre along the moment to the face's
    nearer far corner, the shorter of the two sides: conservative), so each screw takes a tension
    M / (z n) along ``axis`` on top of its shear. The part about the screws' own axis (a single
    screw's torsion, which neither it nor the contact resists) or a moment without a lever is not
    carried: infinite forces.

    Parameters
    ----------
    axis : (3,), optional
        The screws' (mean) direction; needed when the group leaves a moment.
    face : (3, 3), optional
        The outer triangle of the joint face the screws pass through (its plane and corners give
        the contact lever).

    Returns
    -------
    forces : (n, 3)
    contact : dict
        'moment_nm' (the moment left to bearing), 'torsion_nm' (about the screws' axis, not
        carried), 'lever_m', 'tension_n' (total).
    """
    screws = np.asarray(screws, float).reshape(-1, 3)
    n = len(screws)
    if n == 0:
        raise InputError("a box meets its joint without a screw")
    F = np.asarray(force, float)
    cs = screws.mean(axis=0)  # moments about the screws' centre
    M = np.asarray(moment, float) - np.cross(cs - np.asarray(centre, float), F)
    r = screws - cs
    J = np.sum(r * r) * np.eye(3) - r.T @ r
    lam, vec = np.linalg.eigh(J)
    strong = lam >= WEAK_AXIS_RATIO * lam.max() if lam.max() > 0 else np.zeros(3, bool)
    comp = vec.T @ M
    omega = vec[:, strong] @ (comp[strong] / lam[strong])
    f = F / n + np.cross(omega, r)
    left = vec[:, ~strong] @ comp[~strong]
    contact = {"moment_nm": 0.0, "torsion_nm": 0.0, "lever_m": None, "tension_n": 0.0}
    if np.linalg.norm(left) <= 1e-12 * max(1.0, np.linalg.norm(M)):
        return f, contact
    if axis is None or face is None:
        raise InputError("a screw group that leaves a moment to cup bearing needs its axis and face")
    nh = np.asarray(axis, float) / np.linalg.norm(axis)
    face = np.asarray(face, float)
    nf = np.cross(face[1] - face[0], face[2] - face[0])
    nf /= np.linalg.norm(nf)
    # about the screws' own axis: only what the screw group has a lever for (none when it is weak there)
    torsion = float(left @ nh) if n == 1 else 0.0
    m_p = left - torsion * nh
    contact["torsion_nm"] = abs(torsion)
    contact["moment_nm"] = float(np.linalg.norm(m_p))
    if abs(torsion) > 1e-9 * max(1.0, np.linalg.norm(M)):
        return np.full_like(f, np.inf), contact
    if contact["moment_nm"] == 0.0:
        return f, contact
    lh = m_p / np.linalg.norm(m_p)
    # the contact pressure acts along the face normal: the couple's lever of each corner about the line
    arm = np.cross(face - cs, nf) @ lh
    z = float(min(arm.max(), -arm.min()))
    contact["lever_m"] = z
    if z <= 0:
        return np.full_like(f, np.inf), contact
    t = contact["moment_nm"] / z
    contact["tension_n"] = t
    sign = np.where(f @ nh >= 0, 1.0, -1.0)
    return f + (t / n) * sign[:, None] * nh, contact
