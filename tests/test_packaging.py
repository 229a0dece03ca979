"""Every data file the code loads at run time is declared as package data (a wheel would lack it otherwise)."""

from __future__ import annotations

import fnmatch
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _matches(inner: str, pattern: str) -> bool:
    """Whether setuptools' package-data glob ``pattern`` takes ``inner``: a ``*`` stays within one folder
    (``*.js`` takes ``a.js``, not ``client/a.js``), where fnmatch's would cross a ``/``."""
    names, parts = inner.split("/"), pattern.split("/")
    return len(names) == len(parts) and all(fnmatch.fnmatch(n, p) for n, p in zip(names, parts))


def test_every_non_python_file_in_the_packages_is_package_data():
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())
    globs = config["tool"]["setuptools"]["package-data"]
    missing = []
    for package in ("stimuli", "study", "analysis"):
        for path in (ROOT / package).rglob("*"):
            if path.is_dir() or path.suffix in (".py", ".pyc") or "__pycache__" in path.parts:
                continue
            if "node_modules" in path.parts:  # the study client's npm packages: installed by `npm ci`, not shipped
                continue
            rel = path.relative_to(ROOT)
            owner = ".".join(rel.parts[:-1])
            declared = False
            for pkg, patterns in globs.items():
                if owner.startswith(pkg) or ".".join(rel.parts[:len(pkg.split("."))]) == pkg:
                    inner = "/".join(rel.parts[len(pkg.split(".")):])
                    declared |= any(_matches(inner, p) for p in patterns)
            if not declared:
                missing.append(str(rel))
    assert not missing, f"not declared as package data in pyproject.toml: {missing}"
