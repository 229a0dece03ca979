"""The public surface of :mod:`stimuli.facs` is what was meant, and every name in it resolves."""

from __future__ import annotations

import stimuli.facs as facs

EXPECTED = {
    "AU_TABLE", "KINDS", "LATERALITIES", "ActionUnit", "au_codes", "au_info", "lateral_codes",
    "SIDES", "Registry", "IntensityScale", "DEFAULT_SCALE", "EQUAL_SCALE", "INTENSITY_SCALES", "AUSpec",
    "check_weight", "parse_au", "parse_aus", "format_au", "format_aus",
    "AUMapping", "AUEntry", "MappedFace", "AU_MAPPINGS", "ARKIT52_TARGETS", "POSE_AXES", "POSE_KEYS", "target_side", "format_au_table",
    "Recipe", "RecipeSet", "RECIPE_SETS", "recipe_set_names", "expression_names", "get_recipe",
    "recipe_activations", "parse_expression_token", "format_expressions",
}


def test_public_surface():
    assert set(facs.__all__) == EXPECTED
    assert len(facs.__all__) == len(set(facs.__all__))
    for name in facs.__all__:
        assert getattr(facs, name) is not None, name


def test_submodules_declare_their_surface():
    from stimuli.facs import au_table, mapping, notation, recipes

    exported = set()
    for module in (au_table, notation, mapping, recipes):
        assert all(hasattr(module, n) for n in module.__all__), module.__name__
        exported |= set(module.__all__)
    assert exported == EXPECTED
