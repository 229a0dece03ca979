"""Where a protocol file becomes a stimulus design: the TOML schema, its loader and the design's expansion.

A protocol (``protocols/NAME.toml``) says which faces to make, and (in sections later issues define) how to
present them, who takes part and what to analyse. This package reads and checks it and turns its stimulus
section into one request per image:

* :mod:`stimuli.protocol.schema` -- the versioned schema (pydantic v2 models, ``facsim_protocol = 1``);
* :mod:`stimuli.protocol.loader` -- TOML in, every problem out (file, key path, line, message);
* :mod:`stimuli.protocol.checks` -- the checks one key cannot express (recipe sets, the rig, duplicates);
* :mod:`stimuli.protocol.hashing` -- canonical JSON and the protocol hash;
* :mod:`stimuli.protocol.design` -- blocks to :class:`StimulusRequest` lists, stable opaque stimulus ids;
* :mod:`stimuli.protocol.commands` -- ``facsim validate PROTOCOL``.

>>> from stimuli.protocol import load_protocol, expand
>>> proto = load_protocol("protocols/alkawaz2015.toml")     # doctest: +SKIP
>>> len(expand(proto)), proto.hash[:12]                      # doctest: +SKIP
(21, '...')

``protocols/README.md`` documents the file layout with examples.
"""

from .design import FACTOR_KEYS, StimulusRequest, expand, protocol_model
from .hashing import canonical_json
from .loader import Problem, Protocol, ProtocolError, check_file, load_protocol, validate_file
from .schema import SCHEMA_VERSION, ProtocolModel

__all__ = [
    "load_protocol",
    "validate_file",
    "check_file",
    "expand",
    "protocol_model",
    "Problem",
    "ProtocolError",
    "Protocol",
    "ProtocolModel",
    "StimulusRequest",
    "FACTOR_KEYS",
    "SCHEMA_VERSION",
    "canonical_json",
]
