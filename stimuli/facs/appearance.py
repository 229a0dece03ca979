"""What each action unit looks like: the appearance changes of the FACS manual, in facsim's words.

``stimuli/facs/data/appearance.toml`` holds, for each AU, the changes Ekman, Friesen & Hager (2002) list (the
movement of features, changes of shape, bulges, and the wrinkles and furrows that appear), the rig regions where
they are seen, the expression folds the AU drives and, where one was found, a real-face magnitude with its
source. The expression folds each AU drives come from ``stimuli/facs/data/wrinkles.toml``
(:mod:`stimuli.facs.wrinkles`), the one place that names them. The tests check each AU against its regions.

>>> appearance(4).regions
('brows', 'forehead', 'upper_lids')
>>> appearance(4).changes[0].startswith("movement: lowers the brows")
True
"""

from __future__ import annotations

import functools
import tomllib
from dataclasses import dataclass
from importlib import resources

from ..errors import UnknownNameError
from .au_table import au_info
from .wrinkles import load_wrinkles

__all__ = ["AUAppearance", "appearance", "appearance_codes", "appearance_sources"]


@dataclass(frozen=True)
class AUAppearance:
    """The appearance changes of one AU.

    Attributes
    ----------
    code : int
    name : str
        The FACS 2002 name.
    changes : tuple of str
        Each ``"movement: ..."``, ``"shape: ..."``, ``"bulges: ..."`` or ``"wrinkles: ..."``.
    regions : tuple of str
        Rig regions (:mod:`stimuli.rig.regions`) where the change is seen at high intensity.
    wrinkles : tuple of str
        The expression folds the AU drives (:mod:`stimuli.facs.wrinkles`), by name.
    magnitude : str
        A real-face figure with its source key, or ``""``.
    """

    code: int
    name: str
    changes: tuple[str, ...]
    regions: tuple[str, ...]
    wrinkles: tuple[str, ...]
    magnitude: str = ""


@functools.cache
def _table() -> tuple[dict[int, AUAppearance], dict[str, str]]:
    text = (resources.files("stimuli.facs") / "data" / "appearance.toml").read_text(encoding="utf-8")
    data = tomllib.loads(text)
    out = {}
    for key, entry in data["au"].items():
        code = int(key)
        if entry["name"] != au_info(code).name:
            raise ValueError(f"appearance.toml: au.{key} is named {entry['name']!r}, FACS 2002 says "
                             f"{au_info(code).name!r}")
        folds = load_wrinkles()
        driven = tuple(n for n in folds.names if code in folds.folds[n].drivers)
        out[code] = AUAppearance(code, entry["name"], tuple(entry["changes"]), tuple(entry["regions"]), driven,
                                 entry.get("magnitude", ""))
    return out, dict(data["sources"])


def appearance(code: int) -> AUAppearance:
    """The appearance changes of AU ``code``; :class:`~stimuli.errors.UnknownNameError` for a code without an
    entry (head and eye positions have none)."""
    table, _ = _table()
    if code not in table:
        raise UnknownNameError("AU with described appearance changes", code, [str(c) for c in table])
    return table[code]


def appearance_codes() -> tuple[int, ...]:
    """The AU codes described, ascending."""
    return tuple(sorted(_table()[0]))


def appearance_sources() -> dict[str, str]:
    """The citations the entries name: source key -> reference."""
    return dict(_table()[1])
