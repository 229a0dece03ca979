"""What loading a protocol gives: the :class:`Protocol` itself, or a :class:`ProtocolError` with every
:class:`Problem` found (file, key path, line, message)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from ..errors import FacsimError
from .schema import ProtocolModel

__all__ = ["Problem", "ProtocolError", "Protocol"]


@dataclass(frozen=True)
class Problem:
    """One problem of a protocol file: ``file``, ``key`` (a key path, ``""`` for the whole file), ``line``
    (1-based, ``None`` where no line can be named) and ``message``. ``str()`` gives ``FILE:LINE: key: message``."""

    file: str
    key: str
    line: int | None
    message: str

    def __str__(self) -> str:
        where = f"{self.file}:{self.line}" if self.line is not None else self.file
        return f"{where}: {self.key}: {self.message}" if self.key else f"{where}: {self.message}"


class ProtocolError(FacsimError):
    """A protocol file is invalid; ``problems`` lists every :class:`Problem` found."""

    def __init__(self, problems: list[Problem]):
        self.problems = list(problems)
        files = sorted({p.file for p in self.problems})
        head = f"{len(self.problems)} problem{'s' if len(self.problems) != 1 else ''} in protocol {', '.join(files)}"
        super().__init__("\n".join([head + ":", *(str(p) for p in self.problems)]))


@dataclass(frozen=True)
class Protocol:
    """A validated protocol: where it came from (``path``), the validated ``model``
    (:class:`~stimuli.protocol.schema.ProtocolModel`), its canonical ``hash`` (sha256 hex) and its checked
    stimulus ``requests`` (:class:`~stimuli.protocol.design.StimulusRequest`, each with its resolved face)."""

    path: Path
    model: ProtocolModel
    hash: str
    requests: tuple = field(default=(), compare=False, repr=False)

    @property
    def name(self) -> str:
        """The study name (``[study].name``)."""
        return self.model.study.name

    @property
    def stimuli(self):
        """The validated ``[stimuli]`` section."""
        return self.model.stimuli
