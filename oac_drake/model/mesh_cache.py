"""OBJ copies of STL/DAE meshes, which Drake cannot read, in a per-user cache."""

from __future__ import annotations

import hashlib
import os
import tempfile
from pathlib import Path

import numpy as np

from oac_drake.errors import InvalidModelError
from oac_drake.model.robots import ROBOTS_EXTRA_HINT

#: Mesh suffixes Drake reads as they are; the others are converted.
DRAKE_MESH_SUFFIXES = (".obj", ".gltf", ".glb", ".vtk")
CONVERTED_MESH_SUFFIXES = (".stl", ".dae")
#: Grid [m] the vertices of a collision hull are rounded to before the hull is
#: taken: near-duplicate vertices make sliver faces whose edge normals Drake's
#: distance queries refuse. A hull vertex moves by at most sqrt(3)/2 of it.
HULL_VERTEX_GRID = 1e-5


def cache_dir() -> Path:
    """``$XDG_CACHE_HOME/oac-drake``, or ``~/.cache/oac-drake`` when it is unset."""
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "oac-drake"


def file_digest(path: Path) -> str:
    """The first 16 hex digits of the SHA-256 of a file's bytes."""
    return hashlib.sha256(path.read_bytes()).hexdigest()[:16]


def write_atomically(path: Path, data: bytes) -> None:
    """Writes ``data`` to ``path`` by a rename, so no reader sees half a file.

    Two processes writing the same path at once both succeed; the file is
    whole either way and, for a content-keyed name, the same.
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, temporary = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(handle, "wb") as file:
            file.write(data)
        os.replace(temporary, path)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise


def obj_copy(source: Path, convex_hull: bool = False) -> Path:
    """An OBJ file with the geometry of the STL or DAE mesh ``source``.

    Converted once per content: the cached name carries the source's digest,
    so a changed source is converted again and an unchanged one is reused.
    Units are kept (URDF meshes are in metres, or scaled by the URDF).

    Args:
        source: the mesh file.
        convex_hull: write the mesh's convex hull instead, for collision
            geometry: Drake's point-contact and distance queries use a
            mesh's convex hull anyway, and a hull of a scanned gripper
            loads a hundred times faster than its 100k triangles.

    Raises:
        InvalidModelError: trimesh is missing, or cannot read the file (a DAE
            file also needs pycollada).
    """
    # The recipe is part of the name: a cache written by another recipe is not reused.
    kind = f"-hull{HULL_VERTEX_GRID:g}" if convex_hull else ""
    target = cache_dir() / "meshes" / f"{source.stem}-{file_digest(source)}{kind}.obj"
    if target.is_file():
        return target
    try:
        import trimesh
    except ImportError:
        raise InvalidModelError(
            f"{source}: Drake cannot read {source.suffix} meshes and trimesh, which "
            f"converts them, is not installed: {ROBOTS_EXTRA_HINT}"
        ) from None
    try:
        mesh = trimesh.load(str(source), force="mesh", process=False)
    except Exception as error:  # trimesh raises many types for unreadable files
        raise InvalidModelError(f"cannot convert mesh {source} to OBJ: {error}") from error
    if not isinstance(mesh, trimesh.Trimesh):
        raise InvalidModelError(
            f"mesh {source} reads as a {type(mesh).__name__}, not one triangle mesh"
        )
    if len(mesh.vertices) == 0:
        raise InvalidModelError(f"mesh {source} has no vertices")
    if convex_hull:
        digits = round(-np.log10(HULL_VERTEX_GRID))
        mesh = trimesh.Trimesh(np.round(mesh.vertices, digits), mesh.faces).convex_hull
    text = trimesh.exchange.obj.export_obj(mesh, include_normals=False, include_texture=False)
    write_atomically(target, text.encode())
    return target
