"""Object templates: watertight, metric, remeshed, textured, and their symmetry metadata is true."""

import numpy as np
import pytest
import trimesh

from reference_builder import templates
from reference_builder.templates import CATEGORIES, TemplateError, make_template
from zerohoi_env import rotations as rot

# The documented bounding-box extents (module table), metres, sorted descending.
DOCUMENTED_EXTENTS = {
    "guitar": (1.03, 0.38, 0.10),
    "barbell": (1.80, 0.36, 0.36),
    "umbrella": (0.90, 0.85, 0.85),
    "microphone": (0.22, 0.06, 0.06),
    "chair": (0.83, 0.46, 0.46),
    "yoga_ball": (0.55, 0.55, 0.55),
    "wooden_box": (0.45, 0.35, 0.30),
    "flag": (1.50, 0.625, 0.03),
    "mop": (1.35, 0.35, 0.12),
    "camera": (0.145, 0.13, 0.09),
    "volleyball": (0.21, 0.21, 0.21),
    "box": (0.30, 0.30, 0.30),
    "cylinder": (0.30, 0.20, 0.20),
    "sphere": (0.30, 0.30, 0.30),
}


@pytest.fixture(scope="module")
def all_templates():
    return {c: make_template(c) for c in CATEGORIES}


def test_every_category_is_documented():
    assert set(CATEGORIES) == set(DOCUMENTED_EXTENTS)


@pytest.mark.parametrize("category", CATEGORIES)
def test_template_is_watertight_metric_and_remeshed(all_templates, category):
    mesh = all_templates[category]
    assert mesh.is_watertight and mesh.is_volume
    assert np.sort(mesh.extents)[::-1] == pytest.approx(DOCUMENTED_EXTENTS[category], abs=0.01)
    assert np.abs(mesh.bounds.mean(axis=0)).max() < 1e-6, "origin at the bounding-box centre"
    assert mesh.edges_unique_length.max() <= 0.01 + 1e-9
    assert mesh.metadata["category"] == category
    colours = np.asarray(mesh.visual.vertex_colors)
    assert colours.shape == (len(mesh.vertices), 4) and colours.dtype == np.uint8
    # A texture with features: many distinct colours and real contrast.
    assert len(np.unique(colours[:, :3], axis=0)) > 50
    assert colours[:, :3].astype(float).std() > 20


def _surface_distance(mesh, points):
    _, dist, _ = trimesh.proximity.closest_point(mesh, points)
    return dist


@pytest.mark.parametrize("category", CATEGORIES)
def test_symmetry_metadata_maps_the_shape_onto_itself(all_templates, category):
    mesh = all_templates[category]
    sym = mesh.metadata["symmetry"]
    rng = np.random.default_rng(0)
    pts = mesh.vertices[rng.choice(len(mesh.vertices), 150, replace=False)]
    quats = [np.asarray(q) for q in sym["rotations"]]
    assert np.allclose(quats[0], [1, 0, 0, 0])
    if sym["type"] == "axial":
        quats += [rot.from_axis_angle(np.asarray(sym["axis"]) * a) for a in (0.7, 2.1)]
    if sym["type"] == "spherical":
        quats += [rot.normalize(rng.normal(size=4)) for _ in range(2)]
    for q in quats[1:]:
        assert _surface_distance(mesh, rot.rotate(q, pts)).max() < 0.003
    if sym["type"] == "none":
        # A half-turn about z moves an asymmetric object's surface away from itself.
        moved = rot.rotate(rot.from_axis_angle(np.array([0.0, 0.0, np.pi])), pts)
        assert _surface_distance(mesh, moved).max() > 0.02


def test_octahedral_group_is_the_24_cube_rotations():
    q = templates.octahedral_rotations()
    assert q.shape == (24, 4)
    m = rot.to_matrix(q)
    assert np.allclose(np.abs(m).sum(axis=-1), 1.0) and np.allclose(np.linalg.det(m), 1.0)
    assert len({tuple(np.round(x.ravel()).astype(int)) for x in m}) == 24


def test_templates_are_deterministic():
    a, b = make_template("camera"), make_template("camera")
    assert np.array_equal(a.vertices, b.vertices) and np.array_equal(a.visual.vertex_colors, b.visual.vertex_colors)


def test_unknown_category_lists_the_known_ones():
    with pytest.raises(TemplateError, match="known categories: guitar"):
        make_template("spaceship")


def test_user_mesh_is_scaled_to_its_category(tmp_path):
    path = tmp_path / "ball.stl"
    trimesh.creation.icosphere(subdivisions=3, radius=5.0).export(path)  # a ball in the wrong units
    mesh = templates.load_user_template(str(path), category="volleyball")
    assert max(mesh.extents) == pytest.approx(0.21, abs=0.002)
    kept = templates.load_user_template(str(path), category="volleyball", keep_scale=True, max_edge_m=0.5)
    assert max(kept.extents) == pytest.approx(10.0, rel=0.01)


def test_unreadable_mesh_is_a_template_error(tmp_path):
    path = tmp_path / "broken.obj"
    path.write_text("this is not a mesh\n")
    with pytest.raises(TemplateError):
        templates.load_user_template(str(path), category="box")


def test_textured_obj_keeps_its_texture_at_full_resolution(tmp_path):
    from tests.reference_builder import texture_helpers as th
    from zerohoi_env import objects

    path = th.write_textured_cube(tmp_path)
    mesh = templates.load_user_template(str(path), category="box")
    assert mesh.is_watertight and mesh.metadata["appearance"] == "file texture"
    tex = objects.mesh_texture(mesh)
    np.testing.assert_array_equal(tex.image, th.atlas())  # the file's image, not a resampling
    # every remeshed face kept its own side's atlas cell; on the top the UVs are the hand-made map
    centres = mesh.triangles_center
    top = mesh.face_normals[:, 2] > 0.99
    corners = mesh.triangles[top].reshape(-1, 3)
    np.testing.assert_allclose(tex.face_uv[top].reshape(-1, 2), th.top_uv(corners[:, 0], corners[:, 1]), atol=1e-6)
    assert np.all(centres[top][:, 2] > 0.149)
    # the vertex colours (for readers of vertex colours only) are the texture: red inside the +x side
    v = mesh.vertices
    inside = (v[:, 0] > 0.1499) & (np.abs(v[:, 1:]).max(axis=1) < 0.14)
    assert inside.sum() > 100
    np.testing.assert_array_equal(mesh.visual.vertex_colors[inside, :3], np.tile([200, 40, 40], (inside.sum(), 1)))


def test_textured_glb_keeps_its_texture(tmp_path):
    from tests.reference_builder import texture_helpers as th
    from zerohoi_env import objects

    cube = trimesh.load(th.write_textured_cube(tmp_path / "src"), force="mesh")
    cube.export(tmp_path / "cube.glb")
    mesh = templates.load_user_template(str(tmp_path / "cube.glb"), category="box")
    tex = objects.mesh_texture(mesh)
    np.testing.assert_array_equal(tex.image, th.atlas())
    top = mesh.face_normals[:, 2] > 0.99
    corners = mesh.triangles[top].reshape(-1, 3)
    np.testing.assert_allclose(tex.face_uv[top].reshape(-1, 2), th.top_uv(corners[:, 0], corners[:, 1]), atol=1e-5)


def test_untextured_user_mesh_gets_the_procedural_texture(tmp_path):
    from zerohoi_env import objects

    path = tmp_path / "ball.stl"
    trimesh.creation.icosphere(subdivisions=2, radius=0.1).export(path)
    mesh = templates.load_user_template(str(path), category="volleyball")
    assert objects.mesh_texture(mesh) is None and mesh.metadata["appearance"] == "procedural"


@pytest.mark.parametrize("damage", ["missing image", "corrupt image", "missing mtl"])
def test_bad_texture_file_is_a_template_error(tmp_path, damage):
    from tests.reference_builder import texture_helpers as th

    path = th.write_textured_cube(tmp_path)
    if damage == "missing image":
        (tmp_path / "cube.png").unlink()
    elif damage == "corrupt image":
        (tmp_path / "cube.png").write_bytes(b"\x89PNG not really")
    else:
        (tmp_path / "cube.mtl").unlink()
    with pytest.raises(TemplateError, match="cube.png|cube.mtl"):
        templates.load_user_template(str(path), category="box")


def test_glb_with_an_undecodable_texture_is_a_template_error(tmp_path):
    import json
    import struct

    from tests.reference_builder import texture_helpers as th

    trimesh.load(th.write_textured_cube(tmp_path / "src"), force="mesh").export(tmp_path / "cube.glb")
    data = bytearray((tmp_path / "cube.glb").read_bytes())
    (length,) = struct.unpack("<I", data[12:16])
    gltf = json.loads(data[20 : 20 + length])
    view = gltf["bufferViews"][gltf["images"][0]["bufferView"]]
    start = 20 + length + 8 + view.get("byteOffset", 0)
    data[start : start + view["byteLength"]] = bytes(view["byteLength"])  # the PNG's bytes zeroed
    (tmp_path / "bad.glb").write_bytes(bytes(data))
    with pytest.raises(TemplateError, match="none could be decoded"):
        templates.load_user_template(str(tmp_path / "bad.glb"), category="box")
