"""Error classes.

Every error hexmap raises on bad input derives from :class:`HexmapError` and from the
builtin it refines, so ``except ValueError`` keeps working for callers who do not know
hexmap.  Messages name the argument or file, what was expected, what was found and the fix.
"""


class HexmapError(Exception):
    """Base class of every error hexmap raises on purpose."""

    default = "hexmap could not complete the operation."

    def __init__(self, message=None):
        super().__init__(message or self.default)


class MeshFormatError(HexmapError, ValueError):
    """A mesh file could not be read or written (unknown format, corrupt content)."""

    default = "the mesh file could not be read."


class MeshFileNotFoundError(HexmapError, FileNotFoundError):
    """A mesh file named by the user does not exist."""

    default = "the mesh file does not exist."


class InvalidMeshError(HexmapError, ValueError):
    """The mesh content is invalid (no hexahedra, bad indices, NaN coordinates, ...)."""

    default = "the mesh is invalid."


class InvalidArgumentError(HexmapError, ValueError):
    """A function argument has the wrong shape, dtype or value."""

    default = "invalid argument."


class NotBirationalError(HexmapError, ValueError):
    """Weights are not birational for a cell, or a cell is outside Configuration 1."""

    default = "the weights are not birational for some cells."


class OutputExistsError(HexmapError, FileExistsError):
    """An output path would overwrite an input file."""

    default = "refusing to overwrite an input file."


class OutputWriteError(HexmapError, OSError):
    """An output file could not be created or moved into place (permissions, full disk)."""

    default = "the output file could not be written."


class MissingDependencyError(HexmapError, ImportError):
    """An optional dependency needed for this operation is not installed."""

    default = "an optional dependency is missing."
