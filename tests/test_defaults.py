"""One source of truth for each default: the library, the command line and the scenes agree."""

from __future__ import annotations

import inspect

import pytest

from hexfem.fabrication import fabricate
from hexfem.formfinding import default_areal_density, form_find
from pipeline.cli import build_parser
from pipeline.scene import scene_from_dict
from pipeline.stages import _formfind_params


def test_default_areal_density_is_the_default_panels():
    # 12 mm plywood at 550 kg/m^3 (hexfem.materials' table): 6.6 kg/m^2 — not the 600 kg/m^3
    # (7.2 kg/m^2) form finding used to assume while the scene's panels were 550
    assert default_areal_density() == pytest.approx(0.012 * 550.0, rel=1e-12)
    scene = scene_from_dict({"name": "d"})
    assert _formfind_params(scene)["areal_density_kg_m2"] == pytest.approx(default_areal_density())


def test_command_line_scene_and_library_share_their_defaults():
    parser = build_parser()
    ff = parser.parse_args(["formfind", "in.obj", "-o", "out.obj"])
    fab = parser.parse_args(["fabricate", "in.obj", "-o", "out"])
    lib_ff = inspect.signature(form_find).parameters
    lib_fab = inspect.signature(fabricate).parameters
    scene = scene_from_dict({"name": "d"})
    assert float(ff.stiffness) == lib_ff["stiffness"].default == scene.formfind.stiffness
    assert ff.boundary_stiffness_factor == lib_ff["boundary_stiffness_factor"].default \
        == scene.formfind.boundary_stiffness_factor == 1.0
    assert ff.areal_density is None and lib_ff["areal_density_kg_m2"].default is None  # the panels'
    assert fab.hole_diameter == lib_fab["hole_diameter"].default == scene.fabricate.hole_diameter
    assert scene.fabricate.hole_diameter == 0.007  # ISO 273 coarse clearance of an M6 bolt


@pytest.mark.parametrize("key", ["panel_thickness", "wall_height", "wall_thickness", "joint_thickness",
                                 "joint_proportion", "screw_diameter", "screws_per_wall", "edev_limit"])
def test_fabrication_defaults_agree_across_layers(key):
    # the library's keyword, the command line's option and the scene's [fabricate] key of one name
    fab = build_parser().parse_args(["fabricate", "in.obj", "-o", "out"])
    lib = inspect.signature(fabricate).parameters[key].default
    scene = getattr(scene_from_dict({"name": "d"}).fabricate, key)
    assert getattr(fab, key) == lib == scene
