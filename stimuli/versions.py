"""Which software made an output: facsim's version and the versions of the libraries that shape a picture.

The facsim version is hashed into stimulus ids (:meth:`stimuli.protocol.StimulusRequest.stimulus_id`) and
recorded in every picture, export and report, so it is read in this one place.
"""

from __future__ import annotations

import platform
from importlib import metadata

__all__ = ["NOT_INSTALLED", "package_version", "facsim_version", "software_versions"]

#: What a version reads as for a distribution that is not installed (a source checkout run without install).
NOT_INSTALLED = "not installed"

#: The libraries whose versions every picture records.
PICTURE_LIBRARIES = ("moderngl", "numpy", "OpenImageIO")


def package_version(name: str) -> str:
    """The installed version of distribution ``name``, or :data:`NOT_INSTALLED`."""
    try:
        return metadata.version(name)
    except metadata.PackageNotFoundError:
        return NOT_INSTALLED


def facsim_version() -> str:
    """facsim's own version (:data:`NOT_INSTALLED` when it runs from a checkout without being installed)."""
    return package_version("facsim")


def software_versions() -> dict:
    """``{"facsim": ..., "moderngl": ..., "numpy": ..., "OpenImageIO": ..., "python": ...}``."""
    return {"facsim": facsim_version(), **{name: package_version(name) for name in PICTURE_LIBRARIES},
            "python": platform.python_version()}
