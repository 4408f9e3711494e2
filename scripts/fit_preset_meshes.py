"""Fit the xarm7 preset's collision meshes (``mesh_fit="split"``) and write their covers to
``solver/robots/data/xarm7/mesh_covers.json``, which the preset reads instead of fitting them (about
20 s).  Run after a change of ``ftplan.solver.robots.mesh_cover`` that changes the capsules (raise
its ``COVER_VERSION``): ``python scripts/fit_preset_meshes.py``; tests/solver/robots/test_mesh_cover.py checks that
the file holds the current fit of every mesh."""

from __future__ import annotations

from ftplan.solver.robots.presets import DATA_DIR, XARM7_COVERS
from ftplan.solver.robots.urdf_parse import mesh_geometry, read_urdf, save_covers


def preset_meshes(folder: str = "xarm7", urdf: str = "xarm7.urdf") -> list:
    """(file name, V, F) of every collision mesh of the preset's URDF, in the mesh's own frame."""
    robot = read_urdf((DATA_DIR / folder / urdf).read_text())
    out = []
    for link in robot.links:
        for c in link.collisions:
            if c.geometry.mesh is not None:
                V, F = mesh_geometry(c.geometry.mesh.filename, c.geometry.mesh.scale, str(DATA_DIR / folder))
                out.append((c.geometry.mesh.filename.rsplit("/", 1)[-1], V, F))
    return out


if __name__ == "__main__":
    path = DATA_DIR / "xarm7" / XARM7_COVERS
    save_covers(path, preset_meshes())
    print(f"wrote {path}")
