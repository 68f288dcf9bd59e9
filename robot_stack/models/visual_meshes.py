"""A robot's visual geometry from its URDF, with COLLADA meshes converted once to GLB for Rerun.

Rerun's `Asset3D` reads GLB / glTF / OBJ / STL, not the COLLADA (.dae) meshes B1 and Z1 ship
with. `converted_mesh` loads a mesh file with trimesh (pycollada reads COLLADA), drops its
textures, thins it by vertex clustering (vertices merged on a grid of `cell_m`: the shipped
meshes hold up to 250 000 triangles, far more than a viewer needs) and writes a GLB under
<cache>/meshes/ (the cache of robot_stack.models.b1_z1_description.cache_dir); the file name
is a hash of the source file, the cell and this module's version, so it is converted once.

`urdf_geometry` lists each link's visual (or collision) elements with their origin in the
link frame: meshes (resolved `package://` paths) and the primitives box, cylinder, sphere.
"""

from __future__ import annotations

import hashlib
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from robot_stack.models.b1_z1_description import cache_dir

#: Bump when the conversion's output changes for the same inputs.
CONVERTER_VERSION = "1"
DEFAULT_CELL_M = 0.005


@dataclass(frozen=True)
class Geometry:
    """One visual or collision element of a link: `kind` mesh | box | cylinder | sphere, its
    pose in the link frame (translation [m], rotation matrix), and its shape: `mesh` (a file),
    `scale`, `size` (box full extents [m]), `radius`, `length` [m]."""

    kind: str
    translation: np.ndarray
    rotation: np.ndarray
    mesh: Path | None = None
    scale: np.ndarray = field(default_factory=lambda: np.ones(3))
    size: np.ndarray | None = None
    radius: float = 0.0
    length: float = 0.0


def rotation_from_rpy(rpy: np.ndarray) -> np.ndarray:
    """URDF's roll-pitch-yaw [rad] as a rotation matrix (R = Rz(yaw) Ry(pitch) Rx(roll))."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def resolve_package_path(filename: str, robots_dir: Path) -> Path:
    """A URDF mesh file name (package://<pkg>/..., package://example-robot-data/robots/<pkg>/...,
    or a plain path) as a file under example-robot-data's `robots/` folder."""
    if not filename.startswith("package://"):
        return Path(filename)
    rest = filename[len("package://"):]
    prefix = "example-robot-data/robots/"
    rest = rest.removeprefix(prefix)
    return robots_dir / rest


def _floats(text: str | None, default: list[float]) -> np.ndarray:
    return np.array([float(v) for v in text.split()]) if text else np.array(default, float)


def urdf_geometry(urdf_path: Path, robots_dir: Path, element: str = "visual") -> dict[str, list[Geometry]]:
    """Link name -> its `element` ("visual" or "collision") geometries, in file order; links
    without any map to []."""
    root = ET.parse(urdf_path).getroot()
    out: dict[str, list[Geometry]] = {}
    for link in root.iter("link"):
        items = []
        for el in link.findall(element):
            origin = el.find("origin")
            xyz = _floats(origin.get("xyz") if origin is not None else None, [0, 0, 0])
            rpy = _floats(origin.get("rpy") if origin is not None else None, [0, 0, 0])
            geom = el.find("geometry")
            shape = next(iter(geom), None) if geom is not None else None
            if shape is None:
                continue
            pose = {"translation": xyz, "rotation": rotation_from_rpy(rpy)}
            if shape.tag == "mesh":
                items.append(Geometry("mesh", mesh=resolve_package_path(shape.get("filename", ""), robots_dir),
                                      scale=_floats(shape.get("scale"), [1, 1, 1]), **pose))
            elif shape.tag == "box":
                items.append(Geometry("box", size=_floats(shape.get("size"), [0, 0, 0]), **pose))
            elif shape.tag == "cylinder":
                items.append(Geometry("cylinder", radius=float(shape.get("radius", 0)),
                                      length=float(shape.get("length", 0)), **pose))
            elif shape.tag == "sphere":
                items.append(Geometry("sphere", radius=float(shape.get("radius", 0)), **pose))
        out[link.get("name")] = items
    return out


def cluster_vertices(vertices: np.ndarray, faces: np.ndarray, cell_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Vertices merged per grid cell of cell_m [m] (each cell's mean), faces remapped; faces
    that collapse (two corners in one cell) and duplicates dropped."""
    cells = np.floor(vertices / cell_m).astype(np.int64)
    _, index, counts = np.unique(cells, axis=0, return_inverse=True, return_counts=True)
    index = index.reshape(-1)
    merged = np.zeros((counts.size, 3))
    np.add.at(merged, index, vertices)
    merged /= counts[:, None]
    f = index[faces]
    f = f[(f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 0] != f[:, 2])]
    _, first = np.unique(np.sort(f, axis=1), axis=0, return_index=True)
    return merged, f[np.sort(first)]


def converted_mesh(source: Path, cell_m: float = DEFAULT_CELL_M) -> Path:
    """A GLB of the mesh file `source` (any format trimesh reads), thinned on a grid of cell_m
    [m], from the cache (converted on the first call). Raises if it cannot be read."""
    import trimesh

    source = Path(source)
    digest = hashlib.sha256()
    digest.update(source.read_bytes())
    digest.update(f"{cell_m!r}/{CONVERTER_VERSION}".encode())
    out = cache_dir() / "meshes" / f"{source.stem}-{digest.hexdigest()[:16]}.glb"
    if out.is_file():
        return out
    loaded = trimesh.load(str(source), force="mesh", process=False)
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
        raise ValueError(f"{source}: no triangles")
    vertices, faces = cluster_vertices(np.asarray(loaded.vertices, float), np.asarray(loaded.faces), cell_m)
    mesh = trimesh.Trimesh(vertices=vertices, faces=faces, process=False)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(".tmp")
    tmp.write_bytes(mesh.export(file_type="glb"))
    tmp.replace(out)
    return out
