"""URDF visual geometry and the COLLADA -> GLB mesh cache of robot_stack.models.visual_meshes."""

from __future__ import annotations

import numpy as np
import pytest

from robot_stack.models.b1_z1_description import example_robot_data_dir, robot_config
from robot_stack.models.visual_meshes import cluster_vertices, converted_mesh, rotation_from_rpy, urdf_geometry


def test_b1_z1_urdf_visuals_resolve_to_shipped_files():
    robots = example_robot_data_dir()
    visuals = urdf_geometry(robots / robot_config("b1_z1").string("urdf"), robots)
    meshes = [g for items in visuals.values() for g in items if g.kind == "mesh"]
    assert {"trunk", "FL_thigh", "link03", "gripperStator"} <= set(visuals)
    assert len(meshes) >= 20 and all(g.mesh.is_file() for g in meshes)
    assert visuals["trunk"][0].mesh.suffix == ".dae"
    hip = visuals["FR_hip"][0]   # rpy = (pi, 0, 0) in the URDF
    np.testing.assert_allclose(hip.rotation, np.diag([1.0, -1.0, -1.0]), atol=1e-12)
    foot = visuals["FR_foot"][0]
    assert foot.kind == "sphere" and foot.radius == pytest.approx(0.03)


def test_rpy_is_urdf_fixed_axis_order():
    r, p, y = 0.3, -0.2, 1.1
    rx = np.array([[1, 0, 0], [0, np.cos(r), -np.sin(r)], [0, np.sin(r), np.cos(r)]])
    ry = np.array([[np.cos(p), 0, np.sin(p)], [0, 1, 0], [-np.sin(p), 0, np.cos(p)]])
    rz = np.array([[np.cos(y), -np.sin(y), 0], [np.sin(y), np.cos(y), 0], [0, 0, 1]])
    np.testing.assert_allclose(rotation_from_rpy(np.array([r, p, y])), rz @ ry @ rx, atol=1e-12)


def test_clustering_merges_close_vertices_and_drops_collapsed_faces():
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0.001, 0.001, 0.0], [1.0, 1.0, 0.0]], float)
    f = np.array([[0, 1, 2], [3, 1, 2], [0, 3, 1], [1, 4, 2]])
    merged, faces = cluster_vertices(v, f, 0.01)
    assert merged.shape == (4, 3)
    assert faces.shape == (2, 3)   # [3, 1, 2] duplicates [0, 1, 2]; [0, 3, 1] collapses


def test_a_collada_mesh_converts_once_into_the_cache(tmp_path, monkeypatch):
    import trimesh

    monkeypatch.setenv("ROBOT_STACK_CACHE", str(tmp_path))
    source = example_robot_data_dir() / "z1_description" / "meshes" / "visual" / "z1_Link06.dae"
    out = converted_mesh(source, cell_m=0.002)
    assert out.parent == tmp_path / "meshes" and out.suffix == ".glb"
    original = trimesh.load(str(source), force="mesh")
    glb = trimesh.load(str(out), force="mesh")
    assert 0 < len(glb.faces) <= len(original.faces)
    np.testing.assert_allclose(glb.bounds, original.bounds, atol=0.004)
    stamp = out.stat().st_mtime_ns
    assert converted_mesh(source, cell_m=0.002) == out and out.stat().st_mtime_ns == stamp
