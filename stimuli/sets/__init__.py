"""Stimulus sets: a protocol's whole design rendered to a folder of images with a manifest.

* :mod:`stimuli.sets.manifest` — the manifest schema (columns, types), atomic CSV + Parquet writing,
  reading and merging of shards; pandas only, no OpenGL, so the study app and the analysis import it freely;
* :mod:`stimuli.sets.render_set` — planning (what is complete, what to render), worker processes,
  crash-safe writing, resume and shards;
* :mod:`stimuli.sets.progress` — the progress bar;
* :mod:`stimuli.sets.preview` — a set drawn as a contact sheet or a page, grouped by factors;
* :mod:`stimuli.sets.commands` — ``facsim stimuli``, ``facsim manifest merge`` and ``facsim preview``.

The names below are imported on first use, so ``import stimuli.sets`` pulls in neither pandas nor OpenGL.
"""

from ..lazy import lazy_exports

_EXPORTS = {
    "read_manifest": ".manifest", "write_manifest": ".manifest", "merge": ".manifest", "make_frame": ".manifest",
    "FIXED_COLUMNS": ".manifest", "PREFIXES": ".manifest", "ManifestError": ".manifest",
    "render_set": ".render_set", "plan_set": ".render_set", "SetResult": ".render_set", "SetPlan": ".render_set",
    "StimulusSetError": ".render_set", "parse_shard": ".render_set",
    "Progress": ".progress",
}
__all__ = list(_EXPORTS)

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
