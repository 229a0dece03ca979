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
    (1-based, ``None`` where no line can be named) and ``message``. ``str()`` gives ``FILE:LINE: key: message``.

    Attributes
    ----------
    file : str
        The protocol file, as given.
    key : str
        The dotted key path (``stimuli.blocks[0].aus``), ``""`` for the whole file.
    line : int or None
        1-based line of the key.
    message : str
    """

    file: str
    key: str
    line: int | None
    message: str

    def __str__(self) -> str:
        where = f"{self.file}:{self.line}" if self.line is not None else self.file
        return f"{where}: {self.key}: {self.message}" if self.key else f"{where}: {self.message}"


class ProtocolError(FacsimError):
    """A protocol file is invalid; ``problems`` lists every :class:`Problem` found.

    Parameters
    ----------
    problems : list of Problem
        Kept as ``problems``; the message is a head line (count and files) and one line per problem.
    """

    def __init__(self, problems: list[Problem]):
        self.problems = list(problems)
        files = sorted({p.file for p in self.problems})
        head = f"{len(self.problems)} problem{'s' if len(self.problems) != 1 else ''} in protocol {', '.join(files)}"
        super().__init__("\n".join([head + ":", *(str(p) for p in self.problems)]))


@dataclass(frozen=True)
class Protocol:
    """A validated protocol: where it came from (``path``), the validated ``model``
    (:class:`~stimuli.protocol.schema.ProtocolModel`), its canonical ``hash`` (sha256 hex) and its checked
    stimulus ``requests`` (:class:`~stimuli.protocol.design.StimulusRequest`, each with its resolved face).

    Attributes
    ----------
    path : pathlib.Path
    model : ProtocolModel
    hash : str
        sha256 (64 hex digits) of the model's canonical JSON.
    requests : tuple of StimulusRequest
        Not compared: two protocols are equal when path, model and hash are.
    """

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
