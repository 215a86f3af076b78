"""Low-triangle copies of the robot's visual meshes for the simulated head camera.

CPU rendering of the G1 is bound by its ~390k mesh triangles, not by pixels. The
camera therefore renders decimated copies: vertex clustering on a grid (every vertex snaps to
the mean of its cell, collapsed triangles are dropped), which keeps silhouettes to within one
cell and needs nothing beyond NumPy. They are built from the wheel's STL files at first use and
cached under `asset_dir()/mesh_lod/` (a read-only cache just means rebuilding them); they are never
part of the repository.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np

#: Grid cell of the clustering, metres: 5 mm keeps the arms' shape in a 640x480 view.
DEFAULT_CELL_M = 0.005


def read_binary_stl(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """(vertices (V,3), faces (F,3)) of a binary STL; ValueError when it is not one."""
    data = Path(path).read_bytes()
    if len(data) < 84:
        raise ValueError(f"{path}: too short for an STL")
    count = int(np.frombuffer(data, dtype="<u4", count=1, offset=80)[0])
    if len(data) != 84 + 50 * count:
        raise ValueError(f"{path}: not a binary STL (ASCII or truncated)")
    record = np.dtype([("normal", "<f4", 3), ("v", "<f4", (3, 3)), ("attr", "<u2")])
    tris = (
        np.frombuffer(data, dtype=record, count=count, offset=84)["v"]
        .reshape(-1, 3)
        .astype(np.float64)
    )
    verts, inverse = np.unique(tris, axis=0, return_inverse=True)
    return verts, inverse.reshape(-1, 3)


def cluster_decimate(
    verts: np.ndarray, faces: np.ndarray, cell: float
) -> tuple[np.ndarray, np.ndarray]:
    """Vertex clustering: snap vertices to grid cells (cell mean), drop collapsed and repeated faces."""
    keys = np.floor(verts / cell).astype(np.int64)
    _, cluster, counts = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
    cluster = cluster.reshape(-1)
    new_verts = np.zeros((len(counts), 3))
    np.add.at(new_verts, cluster, verts)
    new_verts /= counts[:, None]
    f = cluster[faces]
    keep = (f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 0] != f[:, 2])
    f = f[keep]
    _, first = np.unique(np.sort(f, axis=1), axis=0, return_index=True)
    return new_verts, f[np.sort(first)]


def lod_mesh(stl: Path, cell: float = DEFAULT_CELL_M) -> tuple[np.ndarray, np.ndarray]:
    """Decimated (vertices, faces) of an STL file, from the cache when present."""
    from humdex.assets.cache import asset_dir

    stl = Path(stl)
    key = hashlib.sha256(f"{stl.resolve()}:{stl.stat().st_size}:{cell}".encode()).hexdigest()[:16]
    cached = asset_dir() / "mesh_lod" / f"{stl.stem}_{key}.npz"
    if cached.is_file():
        try:
            with np.load(cached, allow_pickle=False) as data:
                return data["verts"], data["faces"]
        except (OSError, ValueError, KeyError):
            pass  # damaged entry: rebuild
    verts, faces = cluster_decimate(*read_binary_stl(stl), cell)
    try:
        cached.parent.mkdir(parents=True, exist_ok=True)
        tmp = cached.with_name(cached.stem + ".tmp.npz")
        np.savez(tmp, verts=verts, faces=faces)
        tmp.replace(cached)
    except OSError:
        pass  # read-only cache (tests, CI): use the result without caching it
    return verts, faces
