"""The runnable examples in the public docstrings run and give what they say."""

from __future__ import annotations

import pytest

MODULES = ["stimuli", "stimuli.rig.facerig", "stimuli.blend.interpolation", "stimuli.render.renderer",
           "stimuli.facs.notation", "stimuli.facs.recipes", "stimuli.facs.mapping", "stimuli.output.images",
           "stimuli.identity.macro", "stimuli.identity.commands", "stimuli.rig.uv_vertices", "stimuli.facs.wrinkles"]


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name, doctests):
    doctests(name)
