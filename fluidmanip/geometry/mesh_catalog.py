"""The named rigid-body mesh catalog: jugs, cups, containers, tools and the floor.

Every entry is built on first use (see :mod:`fluidmanip.geometry.meshes` and
:mod:`fluidmanip.geometry.teapot`), checked with :func:`~fluidmanip.geometry.loading.validate_solid`
and cached in memory; :func:`get_mesh` returns a fresh copy each call, so callers may transform it.
All meshes are in metres in their body frame (z up; containers stand on z = 0 with the origin at
the centre of the bottom; spouts point to +x).
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass
from enum import Enum

import trimesh

from fluidmanip.errors import MeshError
from fluidmanip.geometry import meshes
from fluidmanip.geometry.loading import validate_solid
from fluidmanip.geometry.teapot import teapot


class MeshRole(Enum):
    """What a catalog mesh is used as in a scene."""

    JUG = "jug"  # pours liquid (has a cavity and a rim or spout)
    CUP = "cup"  # receives liquid
    CONTAINER = "container"  # holds liquid while it is stirred, mixed or scooped
    TOOL = "tool"  # moves through liquid (stick, ladle)
    FLOOR = "floor"  # static ground slab


@dataclass(frozen=True)
class MeshEntry:
    """A catalog mesh: its ``name``, ``role``, a ``build()`` returning the raw mesh, and a description."""

    name: str
    role: MeshRole
    build: Callable[[], trimesh.Trimesh]
    description: str


_ENTRIES = [
    MeshEntry(
        "vase", MeshRole.JUG, meshes.vase, "training jug: vase, r 4.5 cm, h 12 cm, 4 mm wall, ~260 mL below half height"
    ),
    MeshEntry("beaker", MeshRole.JUG, meshes.beaker, "beaker jug: cylinder r 4.5 cm, h 12 cm, pouring lip toward +x"),
    MeshEntry(
        "wine_bottle",
        MeshRole.JUG,
        meshes.wine_bottle,
        "bottle jug: body r 5 cm x 8 cm, shoulder, neck bore r 1.35 cm, h 20 cm",
    ),
    MeshEntry(
        "martini",
        MeshRole.CUP,
        meshes.martini,
        "training cup: conical bowl rim r 7 cm, depth 7 cm, 5 cm stem, foot r 4 cm",
    ),
    MeshEntry(
        "wine",
        MeshRole.CUP,
        meshes.wine,
        "wine cup: ellipsoidal bowl, rim r 4.5 cm, widest r 5.5 cm, depth 8 cm, stem, foot",
    ),
    MeshEntry("floor", MeshRole.FLOOR, meshes.floor, "floor slab 1.5 m x 1.5 m x 2 cm, top face at z = 0"),
    MeshEntry(
        "pot", MeshRole.CONTAINER, meshes.pot, "open pot: inner r 6 cm, h 9 cm, 5 mm wall (~450 mL at 4 cm depth)"
    ),
    MeshEntry("stick", MeshRole.TOOL, meshes.stick, "stirring stick: cylinder r 6 mm, length 20 cm along z from z = 0"),
    MeshEntry(
        "ladle",
        MeshRole.TOOL,
        meshes.ladle,
        "ladle: hemispherical bowl inner r 2.8 cm, handle r 5 mm x 18 cm at 60 deg",
    ),
    MeshEntry(
        "drum",
        MeshRole.CONTAINER,
        meshes.drum,
        "closed mixer drum: inner r 7 cm, inner length 12 cm, 5 mm wall, axis z",
    ),
    MeshEntry(
        "teapot",
        MeshRole.JUG,
        teapot,
        "Utah teapot (Newell 1975): body r 5 cm, 4.5 mm walls, lid welded, open spout +x",
    ),
]

CATALOG: dict[str, MeshEntry] = {e.name: e for e in _ENTRIES}

_built: dict[str, trimesh.Trimesh] = {}
_lock = threading.Lock()


def list_meshes(role: MeshRole | None = None) -> list[str]:
    """Names of the catalog meshes (of one ``role`` if given), in catalog order."""
    return [n for n, e in CATALOG.items() if role is None or e.role is role]


def get_mesh(name: str) -> trimesh.Trimesh:
    """A copy of the catalog mesh ``name`` (metres, body frame); raises :class:`MeshError` if unknown."""
    entry = CATALOG.get(name)
    if entry is None:
        raise MeshError(f"unknown mesh '{name}'; valid names: {', '.join(CATALOG)}")
    with _lock:
        mesh = _built.get(name)
        if mesh is None:
            mesh = validate_solid(entry.build(), name)
            _built[name] = mesh
    return mesh.copy()
