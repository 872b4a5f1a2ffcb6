"""Named engineering materials in SI units: stiffness, Poisson ratio, density, design strength.

The values are nominal, isotropic figures meant for the early design check the pipeline does
(self-weight deflection and utilisation), not a substitute for a code-compliant design:

=============  ========  =====  ============  ================  =====================================
name           E [GPa]   nu     rho [kg/m³]   f_design [MPa]    basis
=============  ========  =====  ============  ================  =====================================
plywood        8.0       0.30   550           12                softwood/poplar plywood, mean bending
birch_plywood  12.0      0.30   680           25                Finnish birch plywood, bending
polycarbonate  2.3       0.37   1200          30                yield ~60 MPa, factor 2
aluminium      69.0      0.33   2700          200               6061-T6, f_y 240 MPa / 1.2
steel          210.0     0.30   7850          235               S235, f_y (gamma_M0 = 1.0)
petg           2.0       0.40   1270          20                FDM print, tensile ~50 MPa, factor 2.5
pla            3.5       0.36   1240          25                FDM print, tensile ~60 MPa, factor 2.5
=============  ========  =====  ============  ================  =====================================

``get_material(name)`` returns one of these (case-insensitive; ``aluminum`` is accepted);
``custom_material(...)`` or ``Material(...)`` makes any other; ``as_material(x)`` accepts either.

Wood-based panels also carry :class:`PanelStrengths`: characteristic strengths in bending,
in-plane tension, compression and panel shear, each checked against its own design value
f_d = k_mod f_k / gamma_M (EN 1995-1-1, 2.4.1 and 3.1.3: gamma_M = 1.2 for plywood, Table
2.3; k_mod by load duration and service class, Table 3.1). The default ``plywood``'s panel
strengths: bending f_m,k = 10 MPa, the perpendicular value of the bending strength class F20/10
of EN 636 (whose classes name the characteristic bending strengths parallel / perpendicular to
the face grain in N/mm², EN 12369-2); the lower of the two because the face-grain direction of
a panel is not modelled. Its in-plane values (f_t,k = f_c,k = 9 MPa, f_v,k = 3 MPa) are
assumptions of the order of softwood plywood of five or more plies, not table values: the
product's declaration of performance (EN 13986, values by EN 12369-2 or tests to EN 789)
replaces them. The 12 MPa ``strength`` of plywood is the nominal mean bending value the von
Mises check of isotropic materials used; the plywood check does not use it.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from types import MappingProxyType
from typing import Mapping

from .errors import InputError
from .validation import positive

__all__ = [
    "K_MOD_PLYWOOD",
    "PanelStrengths",
    "Material",
    "MATERIALS",
    "material_names",
    "get_material",
    "custom_material",
    "as_material",
]


def _check_positive(name: str, value: object, what: str) -> float:
    return positive(name, value, hint=what, number_hint=what)


#: k_mod of plywood (EN 636) by service class and load-duration class, EN 1995-1-1 Table 3.1.
K_MOD_PLYWOOD = {
    1: {"permanent": 0.60, "long-term": 0.70, "medium-term": 0.80, "short-term": 0.90, "instantaneous": 1.10},
    2: {"permanent": 0.60, "long-term": 0.70, "medium-term": 0.80, "short-term": 0.90, "instantaneous": 1.10},
    3: {"permanent": 0.50, "long-term": 0.55, "medium-term": 0.65, "short-term": 0.70, "instantaneous": 0.90},
}


@dataclass(frozen=True)
class PanelStrengths:
    """Characteristic strengths of a wood-based panel and what makes them design values.

    Parameters
    ----------
    f_m_k, f_t_k, f_c_k, f_v_k : float
        Characteristic strengths [Pa]: bending (out of plane), in-plane tension, in-plane
        compression, panel shear (in-plane shear through the thickness).
    gamma_m : float
        Partial factor of the material (EN 1995-1-1 Table 2.3: 1.2 for plywood).
    service_class : int
        1, 2 or 3 (EN 1995-1-1, 2.3.1.3); sets k_mod with the load duration.
    product : str
        The product as declared (standard, class).
    source : str
        Where every value comes from.
    """

    f_m_k: float
    f_t_k: float
    f_c_k: float
    f_v_k: float
    gamma_m: float = 1.2
    service_class: int = 1
    product: str = ""
    source: str = ""

    def __post_init__(self) -> None:
        for name in ("f_m_k", "f_t_k", "f_c_k", "f_v_k", "gamma_m"):
            object.__setattr__(self, name, _check_positive(name, getattr(self, name),
                                                           f"{name} must be a positive number"))
        if self.service_class not in K_MOD_PLYWOOD:
            raise InputError(f"service_class={self.service_class!r} is not allowed; use 1, 2 or 3")

    def k_mod(self, duration: str) -> float:
        """k_mod for a load-duration class (EN 1995-1-1 Table 3.1, plywood)."""
        table = K_MOD_PLYWOOD[self.service_class]
        if duration not in table:
            raise InputError(f"load duration {duration!r} is not allowed; use one of {', '.join(table)}")
        return table[duration]

    def design(self, duration: str) -> dict:
        """Design strengths f_d = k_mod f_k / gamma_M [Pa]: 'f_m_d', 'f_t_d', 'f_c_d', 'f_v_d', with 'k_mod'."""
        k = self.k_mod(duration)
        return {"k_mod": k, "gamma_m": self.gamma_m,
                **{f"f_{c}_d": k * getattr(self, f"f_{c}_k") / self.gamma_m for c in "mtcv"}}

    def to_dict(self) -> dict:
        return {"f_m_k_pa": self.f_m_k, "f_t_k_pa": self.f_t_k, "f_c_k_pa": self.f_c_k, "f_v_k_pa": self.f_v_k,
                "gamma_m": self.gamma_m, "service_class": self.service_class, "product": self.product,
                "source": self.source}


@dataclass(frozen=True)
class Material:
    """An isotropic linear-elastic material (SI units).

    Parameters
    ----------
    name : str
        Identifier used in bills of materials and reports.
    E : float
        Young's modulus [Pa], > 0.
    nu : float
        Poisson ratio, -1 < nu < 0.5.
    density : float
        Mass density [kg/m³], > 0.
    strength : float
        Design strength [Pa] (stress at utilisation 1), > 0.
    description : str
        Free text: grade, source of the values.
    panel : PanelStrengths, optional
        Strengths of a wood-based panel: its stresses are checked in bending, tension,
        compression and shear against these instead of von Mises against ``strength``.
    """

    name: str
    E: float
    nu: float
    density: float
    strength: float
    description: str = ""
    panel: PanelStrengths | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name.strip():
            raise InputError(f"material name={self.name!r} is not allowed; give a non-empty string")
        object.__setattr__(self, "E", _check_positive("E", self.E, "Young's modulus must be a positive number in Pa"))
        object.__setattr__(
            self, "density", _check_positive("density", self.density, "density must be a positive number in kg/m^3")
        )
        object.__setattr__(
            self, "strength", _check_positive("strength", self.strength, "design strength must be a positive number in Pa")
        )
        try:
            nu = float(self.nu)
        except (TypeError, ValueError):
            raise InputError(f"nu={self.nu!r} is not a number; Poisson ratio must be in (-1, 0.5)") from None
        if not (-1.0 < nu < 0.5):
            raise InputError(f"nu={self.nu!r} is not allowed; Poisson ratio must be in (-1, 0.5)")
        object.__setattr__(self, "nu", nu)

    # Derived elastic constants ------------------------------------------------------------
    @property
    def shear_modulus(self) -> float:
        """G = E / (2 (1 + nu)) [Pa]."""
        return self.E / (2.0 * (1.0 + self.nu))

    @property
    def lame(self) -> tuple[float, float]:
        """Lamé parameters (lambda, mu) [Pa] for 3-D elasticity."""
        lam = self.E * self.nu / ((1.0 + self.nu) * (1.0 - 2.0 * self.nu))
        return lam, self.shear_modulus

    @property
    def bulk_modulus(self) -> float:
        """K = E / (3 (1 - 2 nu)) [Pa]."""
        return self.E / (3.0 * (1.0 - 2.0 * self.nu))

    def plate_rigidity(self, thickness: float) -> float:
        """Flexural rigidity D = E t³ / (12 (1 - nu²)) [N·m] of a plate of ``thickness`` [m]."""
        t = _check_positive("thickness", thickness, "plate thickness must be a positive number in m")
        return self.E * t**3 / (12.0 * (1.0 - self.nu**2))

    def with_(self, **changes: object) -> "Material":
        """A copy with some fields changed (validated again)."""
        return replace(self, **changes)  # type: ignore[arg-type]

    def to_dict(self) -> dict:
        """Plain dict with unit-suffixed keys, for JSON summaries."""
        return {
            "name": self.name,
            "E_pa": self.E,
            "nu": self.nu,
            "density_kg_m3": self.density,
            "strength_pa": self.strength,
            "description": self.description,
            "panel": self.panel.to_dict() if self.panel is not None else None,
        }


PLYWOOD_PANEL = PanelStrengths(
    f_m_k=10.0e6, f_t_k=9.0e6, f_c_k=9.0e6, f_v_k=3.0e6, gamma_m=1.2, service_class=2,
    product="plywood to EN 636-2 (humid conditions), bending strength class F20/10",
    source="f_m,k: the perpendicular value of class F20/10 (EN 636, EN 12369-2: the class names the "
           "characteristic bending strengths parallel/perpendicular, N/mm2), the lower one since the "
           "face-grain direction is not modelled; f_t,k, f_c,k, f_v,k: assumed values of the order of "
           "softwood plywood of 5+ plies, to be replaced by the product's declaration of performance "
           "(EN 13986); gamma_M = 1.2 (EN 1995-1-1 Table 2.3); k_mod EN 1995-1-1 Table 3.1, service "
           "class 2 (a sheltered outdoor pavilion)",
)

_TABLE = (
    Material("plywood", 8.0e9, 0.30, 550.0, 12.0e6,
             "softwood/poplar plywood: nominal mean values E 8 GPa, 550 kg/m3, mean bending strength "
             "12 MPa (von Mises check); panel checks against its EN 636 / EN 1995 strengths", PLYWOOD_PANEL),
    Material("birch_plywood", 12.0e9, 0.30, 680.0, 25.0e6, "Finnish birch plywood, bending"),
    Material("polycarbonate", 2.3e9, 0.37, 1200.0, 30.0e6, "PC sheet, yield ~60 MPa / 2"),
    Material("aluminium", 69.0e9, 0.33, 2700.0, 200.0e6, "6061-T6, f_y 240 MPa / 1.2"),
    Material("steel", 210.0e9, 0.30, 7850.0, 235.0e6, "S235, f_y with gamma_M0 = 1.0"),
    Material("petg", 2.0e9, 0.40, 1270.0, 20.0e6, "FDM-printed PETG, tensile ~50 MPa / 2.5"),
    Material("pla", 3.5e9, 0.36, 1240.0, 25.0e6, "FDM-printed PLA, tensile ~60 MPa / 2.5"),
)

MATERIALS: Mapping[str, Material] = MappingProxyType({m.name: m for m in _TABLE})
"""Read-only mapping name -> Material of the built-in materials."""

_ALIASES = {"aluminum": "aluminium", "birch-plywood": "birch_plywood", "pc": "polycarbonate"}


def material_names() -> tuple[str, ...]:
    """Names accepted by :func:`get_material`, in table order."""
    return tuple(MATERIALS)


def get_material(name: str) -> Material:
    """The built-in material called ``name`` (case-insensitive).

    Raises
    ------
    InputError
        If ``name`` is not one of :func:`material_names`.
    """
    key = str(name).strip().lower() if isinstance(name, str) else None
    if key is not None:
        key = _ALIASES.get(key, key)
        if key in MATERIALS:
            return MATERIALS[key]
    raise InputError(f"material={name!r} is not known; allowed: {', '.join(MATERIALS)}")


def custom_material(
    name: str, *, E: float, nu: float, density: float, strength: float, description: str = ""
) -> Material:
    """A user-defined material (SI units), validated like the built-in ones."""
    return Material(name, E, nu, density, strength, description)


def as_material(value: "Material | str | Mapping") -> Material:
    """Accept a Material, a built-in name, or a mapping with keys name, E, nu, density, strength."""
    if isinstance(value, Material):
        return value
    if isinstance(value, str):
        return get_material(value)
    if isinstance(value, Mapping):
        allowed = {"name", "E", "nu", "density", "strength", "description"}
        unknown = set(value) - allowed
        missing = {"name", "E", "nu", "density", "strength"} - set(value)
        if unknown or missing:
            raise InputError(
                f"material={dict(value)!r} is not allowed; a custom material needs keys "
                f"name, E, nu, density, strength (optional description)"
                + (f"; unknown: {sorted(unknown)}" if unknown else "")
                + (f"; missing: {sorted(missing)}" if missing else "")
            )
        return Material(**value)  # type: ignore[arg-type]
    raise InputError(
        f"material={value!r} is not allowed; give a name ({', '.join(MATERIALS)}), a Material or a mapping"
    )
