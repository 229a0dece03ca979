"""The runnable examples in the public docstrings run and give what they say."""

from __future__ import annotations

import doctest
import importlib

import pytest

MODULES = ["stimuli", "stimuli.rig.facerig", "stimuli.blend.interpolation", "stimuli.render.renderer",
           "stimuli.facs.notation", "stimuli.facs.recipes", "stimuli.facs.mapping", "stimuli.output.images",
           "stimuli.identity.macro", "stimuli.identity.commands", "stimuli.rig.uv_vertices", "stimuli.facs.wrinkles"]


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name):
    result = doctest.testmod(importlib.import_module(name), optionflags=doctest.ELLIPSIS)
    assert result.attempted > 0, f"{name} has no runnable example"
    assert result.failed == 0, f"{result.failed} docstring example(s) failed in {name}"
