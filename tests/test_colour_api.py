"""The public surface of stimuli.colour: every exported name resolves, the runnable examples, the lazy colour-science
import."""

from __future__ import annotations

import importlib
import subprocess
import sys

import pytest

MODULES = ["stimuli.colour", "stimuli.colour.cielab", "stimuli.colour.jacques1998", "stimuli.colour.skin_presets",
           "stimuli.colour.tints", "stimuli.colour.specs"]


@pytest.mark.parametrize("name", MODULES)
def test_every_module_declares_its_public_names(name):
    module = importlib.import_module(name)
    for public in module.__all__:
        assert getattr(module, public, None) is not None, (name, public)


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
