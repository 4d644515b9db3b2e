import numpy as np
import pytest
import trimesh

from zerohoi_env import objects


def _l_shape():
    a = trimesh.creation.box((0.4, 0.1, 0.1))
    b = trimesh.creation.box((0.1, 0.1, 0.4), transform=trimesh.transformations.translation_matrix((0.15, 0.0, 0.15)))
    return trimesh.boolean.union([a, b], engine="manifold")


def test_a_mesh_with_a_hole_is_repaired(tmp_path):
    sphere = trimesh.creation.icosphere(subdivisions=3, radius=0.1)
    holed = trimesh.Trimesh(sphere.vertices, sphere.faces[1:], process=False)
    assert objects.watertight_problems(holed) == ["3 boundary edges (holes)"]
    holed.export(tmp_path / "holed.ply")
    repaired = objects.load_mesh(tmp_path / "holed.ply")
    assert repaired.is_watertight
    assert repaired.volume == pytest.approx(sphere.volume, rel=0.01)
    with pytest.raises(objects.ObjectMeshError, match="not watertight.*3 boundary edges.*repair disabled"):
        objects.load_mesh(tmp_path / "holed.ply", repair=False)


def test_an_unrepairable_mesh_is_refused_with_the_reason():
    # A single open sheet has no inside to close onto.
    sheet = trimesh.Trimesh([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], [[0, 1, 2], [1, 3, 2]], process=False)
    with pytest.raises(objects.ObjectMeshError, match="repair failed"):
        objects.ensure_watertight(sheet, name="sheet")


def test_unreadable_and_missing_files(tmp_path):
    (tmp_path / "bad.obj").write_text("this is not a mesh\n")
    with pytest.raises(objects.ObjectMeshError, match="bad.obj"):
        objects.load_mesh(tmp_path / "bad.obj")
    with pytest.raises(objects.ObjectMeshError, match="no such mesh file"):
        objects.load_mesh(tmp_path / "nope.obj")


def test_scale_to_metres(tmp_path):
    trimesh.creation.box((100.0, 200.0, 300.0)).export(tmp_path / "mm.stl")
    np.testing.assert_allclose(objects.load_mesh(tmp_path / "mm.stl", scale=0.001).extents, [0.1, 0.2, 0.3])


def test_convex_box_is_one_hull_with_its_volume():
    box = trimesh.creation.box((0.3, 0.2, 0.1))
    hulls = objects.convex_decomposition(box)
    assert len(hulls) == 1
    assert hulls[0].volume == pytest.approx(0.006, rel=0.01)


def test_l_shape_decomposes_into_several_hulls_and_is_cached(monkeypatch):
    shape = _l_shape()
    hulls = objects.convex_decomposition(shape)
    assert 2 <= len(hulls) <= 12
    union = trimesh.boolean.union(hulls, engine="manifold")
    assert union.volume == pytest.approx(shape.volume, rel=0.10)
    assert objects.decomposition_cache_path(shape).is_file()

    import coacd

    def no_second_run(*args, **kwargs):
        raise AssertionError("CoACD ran again: the cache was not used")

    monkeypatch.setattr(coacd, "run_coacd", no_second_run)
    again = objects.convex_decomposition(shape)
    assert [len(h.vertices) for h in again] == [len(h.vertices) for h in hulls]


def test_remesh_bounds_the_edge_length_and_keeps_the_shape():
    box = trimesh.creation.box((0.3, 0.2, 0.1))
    fine = objects.remesh(box, max_edge_m=0.01)
    assert fine.edges_unique_length.max() <= 0.01 + 1e-9
    assert fine.volume == pytest.approx(box.volume, rel=1e-9)
    with pytest.raises(ValueError, match="max_edge_m"):
        objects.remesh(box, max_edge_m=0.0)


def test_mass_properties_at_the_paper_density():
    props = objects.mass_properties(trimesh.creation.box((0.3, 0.2, 0.1)))
    assert props.mass_kg == pytest.approx(0.6)
    # solid box: I_xx = m (b^2 + c^2) / 12
    assert props.inertia[0, 0] == pytest.approx(0.6 * (0.2**2 + 0.1**2) / 12)
    np.testing.assert_allclose(props.com, 0.0, atol=1e-12)
