"""The exceptions cellmesh raises.

Every error cellmesh raises on purpose is a :class:`CellmeshError`. Each class also derives from
the matching built-in, so ``except FileNotFoundError`` and ``except ValueError`` keep working.
The native module maps each variant of the Rust core's error enum to exactly one of these.
"""

from __future__ import annotations

__all__ = [
    "CellmeshError",
    "MeshIOError",
    "MeshFileNotFoundError",
    "MeshPermissionError",
    "MeshIsADirectoryError",
    "MeshParseError",
    "UnsupportedFormatError",
    "InvalidMeshError",
    "InvalidArgumentError",
    "MissingDependencyError",
    "VerificationError",
]


class CellmeshError(Exception):
    """Base class of every error cellmesh raises on purpose."""


class MeshIOError(CellmeshError, OSError):
    """A file could not be read or written."""


class MeshFileNotFoundError(MeshIOError, FileNotFoundError):
    """An input file does not exist."""


class MeshPermissionError(MeshIOError, PermissionError):
    """The operating system refused access to a file."""


class MeshIsADirectoryError(MeshIOError, IsADirectoryError):
    """A directory was given where a file was expected."""


class MeshParseError(CellmeshError, ValueError):
    """A file is not valid in its format; the message names the file and the line or byte."""


class UnsupportedFormatError(CellmeshError, ValueError):
    """No reader or writer exists for a file's extension."""


class InvalidMeshError(CellmeshError, ValueError):
    """Arrays do not form a valid mesh (wrong shapes, out-of-range indices, ...)."""


class InvalidArgumentError(CellmeshError, ValueError):
    """An option is outside its documented range."""


class MissingDependencyError(CellmeshError, ImportError):
    """An optional dependency is not installed; the message gives the install command."""


class VerificationError(CellmeshError, ValueError):
    """A conditioned surface failed a required check; ``verification`` holds every check."""

    def __init__(self, message: str, verification=None):
        super().__init__(message)
        self.verification = verification
