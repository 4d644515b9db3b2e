"""Imported motions become bundles whose object keeps the user mesh's UV texture."""

import numpy as np
import pytest
import trimesh

from reference_builder import templates
from reference_builder.from_motion import bundle_mesh, save_task_from_motion
from tests.reference_builder import texture_helpers as th
from zerohoi_env import objects
from zerohoi_env.formats.generic import load_generic
from zerohoi_env.tasks import load_task


def _imported_motion(tmp_path, mesh_path):
    """A 15-frame joints + object-pose file, imported the way a user's motion is (generic importer)."""
    ref = load_task("BoxHold").reference.slice(0, 15)
    npz = tmp_path / "motion.npz"
    np.savez(npz, joints=ref.joints, object_pos=ref.object_pos, object_rot=ref.object_rot)
    return load_generic(npz, fps=30.0, object_mesh=mesh_path)


def _texel_at(texture, uv):
    """(N, 3) nearest texels of ``texture`` at (N, 2) UVs (v up, image rows down)."""
    h, w = texture.image.shape[:2]
    col = np.clip(np.floor(uv[:, 0] * w).astype(int), 0, w - 1)
    row = np.clip(np.floor((1.0 - uv[:, 1]) * h).astype(int), 0, h - 1)
    return texture.image[row, col]


def _centre_uv(texture):
    """(F, 2) UV at each face's centroid (the mean of its corners' UVs: UVs are linear on a face)."""
    return texture.face_uv.mean(axis=1)


def _assert_cube_colours(mesh):
    """Every side of ``mesh`` (the helper's cube) shows its own colour of ``th.FACES``, the +z
    side its checkerboard, as sampled from the mesh's texture at its faces' centroids."""
    texture = objects.mesh_texture(mesh)
    assert texture is not None
    np.testing.assert_array_equal(texture.image, th.atlas())
    centres, normals, colours = mesh.triangles_center, mesh.face_normals, _texel_at(texture, _centre_uv(texture))
    for normal, (_, colour) in th.FACES.items():
        n = np.asarray(normal, float)
        # faces of this side, away from its edges (where a nearest texel could be the next cell's)
        side = (normals @ n > 0.99) & (np.abs(centres - np.outer(centres @ n, n)).max(axis=1) < th.HALF_M - 0.01)
        assert side.sum() >= 20, normal
        if colour is not None:
            np.testing.assert_array_equal(colours[side], np.tile(colour, (side.sum(), 1)), err_msg=str(normal))
            continue
        # the +z side's checkerboard, worked out from the position: CHECKS squares per side along
        # x (atlas columns) and y (atlas rows, which run down the image while y runs up)
        s = (centres[side, 0] + th.HALF_M) / (2 * th.HALF_M) * th.CHECKS
        t = (th.HALF_M - centres[side, 1]) / (2 * th.HALF_M) * th.CHECKS
        clear = (np.abs(s - np.round(s)) > 0.2) & (np.abs(t - np.round(t)) > 0.2)
        assert clear.sum() >= 10
        white = (np.floor(s[clear]) + np.floor(t[clear])) % 2 == 0
        np.testing.assert_array_equal(colours[side][clear], np.repeat(np.where(white, 255, 0)[:, None], 3, axis=1))


def test_imported_textured_obj_keeps_its_texture_in_the_saved_bundle(tmp_path):
    motion = _imported_motion(tmp_path, th.write_textured_cube(tmp_path / "src"))
    task = load_task(save_task_from_motion(motion, tmp_path / "ImportedCube"))
    assert (tmp_path / "ImportedCube" / "texture.png").is_file()
    # the file's frame and size are kept: the imported object poses refer to them
    np.testing.assert_allclose(task.object_mesh.bounds, [[-th.HALF_M] * 3, [th.HALF_M] * 3], atol=1e-6)
    _assert_cube_colours(task.object_mesh)


def test_a_textured_mesh_given_in_memory_keeps_its_texture(tmp_path):
    given = templates.load_user_template(str(th.write_textured_cube(tmp_path)), category="box", max_edge_m=0.1)
    mesh = bundle_mesh(given)
    assert len(mesh.faces) > len(given.faces)  # remeshed to the import's finer edge bound
    _assert_cube_colours(mesh)


def test_untextured_mesh_file_gets_no_texture(tmp_path):
    path = tmp_path / "box.stl"
    trimesh.creation.box((0.3, 0.2, 0.1)).export(path)
    assert objects.mesh_texture(bundle_mesh(path)) is None


def test_a_missing_texture_image_is_refused_not_dropped(tmp_path):
    path = th.write_textured_cube(tmp_path / "src")
    (path.parent / "cube.png").unlink()
    with pytest.raises(templates.TemplateError, match="cube.png"):
        save_task_from_motion(_imported_motion(tmp_path, path), tmp_path / "Broken")
