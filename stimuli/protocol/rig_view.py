"""The rig a protocol is checked on, as the schema and the checks see it: loaded when first needed, with the
rig's AU mapping and a cache of which AU tokens it can show.

The schema checks AU tokens one at a time (the view travels in pydantic's validation context as
``{"rig": as_rig(rig)}``); :mod:`stimuli.protocol.checks` resolves whole faces on the same view.
"""

from __future__ import annotations

from ..errors import FacsimError
from ..facs.mapping import AUMapping
from ..facs.notation import parse_au
from ..rig import FaceRig

__all__ = ["RigView", "as_rig"]


class RigView:
    """A rig (default: the packaged head, loaded on first use), its AU mapping and per-token answers."""

    def __init__(self, rig: FaceRig | None = None):
        self._rig = rig
        self._mapping: AUMapping | None = None
        self._tokens: dict[str, str | None] = {}

    @property
    def rig(self) -> FaceRig:
        if self._rig is None:
            self._rig = FaceRig.default()
        return self._rig

    @property
    def mapping(self) -> AUMapping:
        if self._mapping is None:
            self._mapping = AUMapping.for_rig(self.rig)
        return self._mapping

    def au_problem(self, token: str) -> str | None:
        """Why the rig cannot show this AU token, or ``None``."""
        if token not in self._tokens:
            try:
                self.mapping.shape_weights([parse_au(token)], self.rig.target_names)
                self._tokens[token] = None
            except FacsimError as exc:
                self._tokens[token] = str(exc)
        return self._tokens[token]


_DEFAULT = RigView()


def as_rig(rig: "FaceRig | RigView | None" = None) -> RigView:
    """The checks' view of a rig: ``None`` (the default head, one view shared by every check), a
    :class:`~stimuli.rig.FaceRig`, or already a view."""
    if rig is None:
        return _DEFAULT
    return rig if isinstance(rig, RigView) else RigView(rig)
