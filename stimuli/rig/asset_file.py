"""Reading the arrays of a packaged or user ``.npz`` asset (a rig, its wrinkle maps, the identity targets).

Every asset is read the same way: the file opened by us (``np.load`` leaks its handle when a truncated zip fails
to parse), no pickles, every array read at once, and any fault reported as a :class:`~stimuli.errors.RigError`
that names the file and, for a missing array, the array.
"""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np

from ..errors import RigError

__all__ = ["read_arrays"]


def read_arrays(path: "str | Path", what: str, *, missing: str = "not found",
                need: tuple[str, ...] = ()) -> dict[str, np.ndarray]:
    """The arrays of the ``.npz`` at ``path``, by name.

    Parameters
    ----------
    path : str or Path
        The asset file.
    what : str
        What the file holds, for the messages ("rig", "wrinkle maps"...).
    missing : str
        The message's end when the file does not exist (how to build it, for a packaged asset).
    need : tuple of str
        Arrays the file must hold.

    Returns
    -------
    dict of str to ndarray

    Raises
    ------
    RigError
        The file is missing, not a readable ``.npz``, or lacks one of ``need``.
    """
    path = Path(path)
    if not path.is_file():
        raise RigError(f"{path}: {what} {missing}")
    try:
        with open(path, "rb") as fh, np.load(fh, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
        raise RigError(f"{path}: not a readable {what} file ({exc})") from exc
    for name in need:
        if name not in arrays:
            raise RigError(f"{path}: array '{name}' is missing")
    return arrays
