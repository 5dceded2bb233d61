"""Provenance: the versions of Python and of the packages that shape a case's numbers."""

from __future__ import annotations

import functools
import platform
from importlib import metadata

PACKAGES = ("quadstudy", "numpy", "scipy", "pydantic", "mcap", "proxsuite", "cvxpy", "clarabel", "daqp")


@functools.cache
def package_versions() -> dict[str, str]:
    """Versions of Python and of the packages that shape the numbers (read without importing)."""
    versions = {"python": platform.python_version()}
    for package in PACKAGES:
        try:
            versions[package] = metadata.version(package)
        except metadata.PackageNotFoundError:
            continue
    return versions
