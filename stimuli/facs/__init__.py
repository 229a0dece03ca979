"""Where AUs become shape weights: the FACS layer of facsim.

* :mod:`stimuli.facs.au_table` -- every FACS code with its FACS 2002 name, basis, kind and laterality;
* :mod:`stimuli.facs.notation` -- AU tokens (``L12C``, ``12:0.7``), intensity letters, name registries;
* :mod:`stimuli.facs.mapping` -- AU -> rig-target mapping per rig (``data/hm08.toml``, ``data/arkit52.toml``),
  combining rule, head pose;
* :mod:`stimuli.facs.recipes` -- cited expression recipe sets (``alkawaz2015``, ``emfacs``).

>>> from stimuli.facs import AUMapping, recipe_activations
>>> aus = recipe_activations("emfacs", "happiness", 0.7)
>>> [str(a) for a in aus]
['6:0.700', '12:0.700']
"""

from stimuli.facs.au_table import AU_TABLE, KINDS, LATERALITIES, ActionUnit, au_codes, au_info, lateral_codes
from stimuli.facs.mapping import (
    ARKIT52_TARGETS,
    AU_MAPPINGS,
    POSE_AXES,
    POSE_KEYS,
    AUEntry,
    AUMapping,
    MappedFace,
    format_au_table,
    target_side,
)
from stimuli.facs.notation import (
    DEFAULT_SCALE,
    EQUAL_SCALE,
    INTENSITY_SCALES,
    SIDES,
    AUSpec,
    IntensityScale,
    Registry,
    canonical_token,
    check_weight,
    format_au,
    format_aus,
    parse_au,
    parse_aus,
    scale_activations,
)
from stimuli.facs.recipes import (
    RECIPE_SETS,
    Recipe,
    RecipeSet,
    expression_names,
    format_expressions,
    get_recipe,
    parse_expression_token,
    recipe_activations,
    recipe_set_names,
)

from stimuli.facs import au_table as _au_table
from stimuli.facs import mapping as _mapping
from stimuli.facs import notation as _notation
from stimuli.facs import recipes as _recipes

# the public surface is the union of the modules' own __all__ (tests/test_facs_api.py states it in full)
__all__ = [*_au_table.__all__, *_notation.__all__, *_mapping.__all__, *_recipes.__all__]
