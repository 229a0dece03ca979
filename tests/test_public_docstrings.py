"""The public API's docstrings carry numpydoc sections that name what the signature takes.

Every public callable the README's "Python" section shows, and every callable in ``stimuli.__all__``,
``stimuli.protocol.__all__`` and ``stimuli.sets.__all__``, is listed below with what its docstring must have:
a ``Parameters`` section (``Attributes`` for record classes the library returns rather than callers build)
naming every parameter of its signature, a ``Returns`` section for functions that return something, and a
``Raises`` section where the function raises on bad input. A parameter added without documentation fails
here, and so does a public name added to one of those ``__all__`` lists without an entry below.
"""

from __future__ import annotations

import importlib
import inspect
import re

import pytest

P, A = "Parameters", "Attributes"

# (object path, section naming the signature's parameters, needs Returns, needs Raises)
PUBLIC = [
    # stimuli.__all__
    ("stimuli.DomainMap", P, False, False),
    ("stimuli.blend", P, True, True),
    ("stimuli.blend_batch", P, True, True),
    ("stimuli.grid", P, True, True),
    ("stimuli.interpolate", P, True, True),
    ("stimuli.map_weights", P, True, True),
    ("stimuli.vertex_normals", P, True, False),
    ("stimuli.FaceRig", A, False, False),
    ("stimuli.FaceSpec", P, False, False),
    ("stimuli.ResolvedFace", A, False, False),
    ("stimuli.resolve", P, True, True),
    ("stimuli.domain_map", P, True, True),
    ("stimuli.FaceRenderer", P, False, True),
    ("stimuli.RenderOptions", P, False, False),
    ("stimuli.render_image", P, True, True),
    ("stimuli.export_face_mesh", P, True, True),
    # methods and other names the README's "Python" section uses
    ("stimuli.FaceRig.default", P, True, True),
    ("stimuli.FaceSpec.parse", P, True, True),
    ("stimuli.face.Expression", P, False, False),
    ("stimuli.face.Expression.parse", P, True, True),
    ("stimuli.DomainMap.expression_weights", P, True, True),
    ("stimuli.DomainMap.shape_weights", P, True, True),
    ("stimuli.DomainMap.shape_weights_grid", P, True, True),
    ("stimuli.FaceRenderer.render", P, True, True),
    ("stimuli.FaceRenderer.render_preview", P, True, True),
    ("stimuli.facs.parse_au", P, True, True),
    ("stimuli.picture.image.render_pixels", P, True, True),
    ("stimuli.picture.look.resolve_look", P, True, True),
    ("stimuli.identity.identity_rig", P, True, True),
    ("stimuli.identity.calibration.calibration_factors", P, True, True),
    ("stimuli.rig.importing.import_rig", P, True, True),
    ("stimuli.motion.Timeline", A, False, False),
    ("stimuli.motion.Timeline.expression", P, True, True),
    ("stimuli.motion.Timeline.morph", P, True, True),
    ("stimuli.motion.Timeline.path", P, True, True),
    ("stimuli.motion.Timeline.frame_times", P, True, True),
    ("stimuli.motion.Timeline.face_at", P, True, True),
    ("stimuli.motion.Timeline.shape_weights", P, True, True),
    ("stimuli.motion.Phases", P, False, True),
    ("stimuli.motion.Blinks", P, False, True),
    ("stimuli.motion.Easing", P, False, True),
    ("stimuli.picture.clip.render_clip", P, True, True),
    # stimuli.protocol.__all__
    ("stimuli.protocol.load_protocol", P, True, True),
    ("stimuli.protocol.validate_file", P, True, False),
    ("stimuli.protocol.check_file", P, True, False),
    ("stimuli.protocol.expand", P, True, False),
    ("stimuli.protocol.protocol_model", P, True, True),
    ("stimuli.protocol.Problem", A, False, False),
    ("stimuli.protocol.ProtocolError", P, False, False),
    ("stimuli.protocol.Protocol", A, False, False),
    ("stimuli.protocol.ProtocolModel", A, False, False),
    ("stimuli.protocol.StimulusRequest", A, False, False),
    ("stimuli.protocol.canonical_json", P, True, True),
    # stimuli.sets.__all__
    ("stimuli.sets.read_manifest", P, True, True),
    ("stimuli.sets.write_manifest", P, True, True),
    ("stimuli.sets.merge", P, True, True),
    ("stimuli.sets.make_frame", P, True, True),
    ("stimuli.sets.render_set", P, True, True),
    ("stimuli.sets.plan_set", P, True, True),
    ("stimuli.sets.parse_shard", P, True, True),
    ("stimuli.sets.SetResult", A, False, False),
    ("stimuli.sets.SetPlan", A, False, False),
    ("stimuli.sets.Progress", P, False, False),
]

# public names with no signature of their own to document: constants, and exceptions that take a message
NOT_CHECKED = {
    "stimuli.FacsimError", "stimuli.sets.ManifestError", "stimuli.sets.StimulusSetError",
    "stimuli.protocol.FACTOR_KEYS", "stimuli.protocol.SCHEMA_VERSION",
    "stimuli.sets.FIXED_COLUMNS", "stimuli.sets.PREFIXES",
}


def _resolve(path: str):
    """The object at a dotted path: the longest importable module prefix, then attributes.

    A package's public function may share its name with a sub-module (``stimuli.sets.render_set``); once that
    sub-module is imported, the package attribute can be the module, so the function is taken from it.
    """
    parts = path.split(".")
    for cut in range(len(parts) - 1, 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:cut]))
        except ImportError:
            continue
        for name in parts[cut:]:
            obj = getattr(obj, name)
            if inspect.ismodule(obj):
                obj = getattr(obj, name)
        return obj
    raise ImportError(path)


def _section(doc: str, title: str) -> list[str] | None:
    """The lines of a numpydoc section (the title underlined with dashes), or None when there is none."""
    lines = doc.splitlines()
    for i in range(len(lines) - 1):
        if lines[i].strip() == title and re.fullmatch(r"\s*-{3,}\s*", lines[i + 1]):
            body = []
            for j in range(i + 2, len(lines)):
                if j + 1 < len(lines) and lines[j].strip() and re.fullmatch(r"\s*-{3,}\s*", lines[j + 1]):
                    break  # the next section's title
                body.append(lines[j])
            return body
    return None


def _documented_names(body: list[str]) -> set[str]:
    """Names the entries of a Parameters/Attributes section give (``a, b : type``; ``a : t; b : t``)."""
    indent = min((len(s) - len(s.lstrip()) for s in body if s.strip()), default=0)
    names: set[str] = set()
    for line in body:
        if not line.strip() or len(line) - len(line.lstrip()) > indent:
            continue  # blank, or an entry's description
        for entry in line.split(";"):
            head = entry.split(" : ")[0] if " : " in entry else entry
            names.update(n.strip() for n in head.split(","))
    return names


def _parameters(obj) -> list[str]:
    out = []
    for p in inspect.signature(obj).parameters.values():
        if p.name in ("self", "cls"):
            continue
        out.append({p.VAR_POSITIONAL: f"*{p.name}", p.VAR_KEYWORD: f"**{p.name}"}.get(p.kind, p.name))
    return out


def test_every_public_name_is_listed():
    """A name added to a public ``__all__`` needs an entry here (and so its docstring sections)."""
    listed = {path for path, *_ in PUBLIC} | NOT_CHECKED
    for module in ("stimuli", "stimuli.protocol", "stimuli.sets"):
        names = importlib.import_module(module).__all__
        missing = [f"{module}.{n}" for n in names if f"{module}.{n}" not in listed]
        assert not missing, f"public names without a docstring check: {missing}"


@pytest.mark.parametrize("path, params_section, returns, raises", PUBLIC, ids=[p for p, *_ in PUBLIC])
def test_docstring_sections(path, params_section, returns, raises):
    obj = _resolve(path)
    doc = inspect.getdoc(obj) or ""
    params = _parameters(obj)
    if params:
        body = _section(doc, params_section)
        assert body is not None, f"{path}: no {params_section} section"
        undocumented = [p for p in params if p not in _documented_names(body)]
        assert not undocumented, f"{path}: {params_section} does not name {undocumented}"
    if returns:
        body = _section(doc, "Returns")
        assert body and any(s.strip() for s in body), f"{path}: no Returns section"
    if raises:
        body = _section(doc, "Raises")
        assert body and any(s.strip() for s in body), f"{path}: no Raises section"


def test_section_parser():
    doc = inspect.cleandoc("""Summary.

    Parameters
    ----------
    a, b : int
        Two numbers; the second may be ``c : d`` in prose.
    e : str; f : float
    *args
        More.

    Returns
    -------
    int
    """)
    assert _documented_names(_section(doc, "Parameters")) == {"a", "b", "e", "f", "*args"}
    assert _section(doc, "Returns") == ["int"]
    assert _section(doc, "Raises") is None
