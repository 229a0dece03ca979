"""The public surface of stimuli.colour: what __all__ holds, the runnable examples, the lazy colour-science import."""

from __future__ import annotations

import importlib
import subprocess
import sys

import pytest

import stimuli.colour as colour_pkg

EXPECTED = {
    "linear_srgb_to_xyz", "xyz_to_linear_srgb", "xyz_to_lab", "lab_to_xyz", "linear_srgb_to_lab", "lab_to_linear_srgb",
    "delta_e_2000", "ita_degrees", "ita_category", "ITA_CATEGORIES",
    "skin_reflectance", "skin_albedo", "skin_lab", "fit_skin_parameters", "WAVELENGTHS", "MELANIN_RANGE",
    "HAEMOGLOBIN_RANGE",
    "SkinPreset", "SKIN_PRESETS", "get_skin_preset", "skin_preset_names", "surface_colours", "surface_labs", "SURFACES",
    "format_skin_presets",
    "Tint", "TintSpec", "TINTS", "REGIONS", "get_tint", "tint_names", "apply_tint",
    "SkinSpec", "parse_skin", "parse_tint",
}

MODULES = ["stimuli.colour", "stimuli.colour.cielab", "stimuli.colour.jacques1998", "stimuli.colour.skin_presets",
           "stimuli.colour.tints", "stimuli.colour.specs"]


def test_public_surface_is_what_we_meant():
    assert set(colour_pkg.__all__) == EXPECTED
    assert len(colour_pkg.__all__) == len(EXPECTED)
    for name in EXPECTED:
        assert getattr(colour_pkg, name) is not None


@pytest.mark.parametrize("name", MODULES)
def test_every_module_declares_its_public_names(name):
    module = importlib.import_module(name)
    for public in module.__all__:
        assert hasattr(module, public), (name, public)


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name, doctests):
    doctests(name)


def test_importing_the_package_does_not_import_colour_science():
    code = "import sys, stimuli.colour; print('colour' in sys.modules)"
    out = subprocess.run([sys.executable, "-W", "error", "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_colour_science_imports_without_a_warning_escaping():
    code = ("import warnings; warnings.simplefilter('error'); "
            "from stimuli.colour.cielab import colour_science; print(colour_science().__version__)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip()
