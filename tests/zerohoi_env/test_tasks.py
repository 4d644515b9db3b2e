import json
import shutil

import numpy as np
import pytest

from zerohoi_env.procedural import box_hold_bundle
from zerohoi_env.tasks import TaskBundle, TaskFormatError, builtin_tasks_dir, find_task, list_tasks


@pytest.fixture(scope="module")
def bundle():
    return box_hold_bundle()


def test_save_load_round_trip_keeps_content_hash(bundle, tmp_path):
    bundle.save(tmp_path / "t")
    back = TaskBundle.load(tmp_path / "t")
    assert back.content_hash() == bundle.content_hash()
    assert back.contact == bundle.contact and back.hand_contact == bundle.hand_contact
    np.testing.assert_allclose(back.reference.joints, bundle.reference.joints, atol=1e-5)
    np.testing.assert_array_equal(back.milestone_frames, bundle.milestone_frames)
    assert back.reference.num_frames == 90 and back.reference.fps == 30.0


def test_shipped_box_hold_is_current(bundle):
    shipped = TaskBundle.load("BoxHold")
    assert shipped.content_hash() == bundle.content_hash(), "rebuild with: zerohoi suite BoxHold"
    assert "BoxHold" in list_tasks()
    assert find_task("BoxHold") == builtin_tasks_dir() / "BoxHold"


def test_registry_reads_the_task_path(bundle, tmp_path, monkeypatch):
    bundle.save(tmp_path / "MyTask")
    monkeypatch.setenv("ZEROHOI_TASK_PATH", str(tmp_path))
    assert list_tasks()["MyTask"] == tmp_path / "MyTask"
    assert TaskBundle.load("MyTask").name == "BoxHold"
    with pytest.raises(TaskFormatError, match="known: .*BoxHold.*MyTask"):
        find_task("NoSuchTask")


def test_clear_errors_for_broken_bundles(bundle, tmp_path):
    bundle.save(tmp_path / "t")
    broken = tmp_path / "broken"

    def fresh():
        if broken.exists():
            shutil.rmtree(broken)
        shutil.copytree(tmp_path / "t", broken)

    fresh()
    (broken / "reference.npz").unlink()
    with pytest.raises(TaskFormatError, match="reference.npz: no such file"):
        TaskBundle.load(broken)

    fresh()
    (broken / "task.json").write_text("{not json")
    with pytest.raises(TaskFormatError, match="invalid JSON"):
        TaskBundle.load(broken)

    fresh()
    meta = json.loads((broken / "task.json").read_text())
    meta["contact"].append("L_Finger")
    (broken / "task.json").write_text(json.dumps(meta))
    with pytest.raises(TaskFormatError, match=r"contact: unknown body parts \['L_Finger'\]"):
        TaskBundle.load(broken)

    fresh()
    meta = json.loads((broken / "task.json").read_text())
    meta["separate"].append("L_Wrist")
    (broken / "task.json").write_text(json.dumps(meta))
    with pytest.raises(TaskFormatError, match="labelled both ways"):
        TaskBundle.load(broken)

    fresh()
    for hull in (broken / "collision").iterdir():
        hull.unlink()
    with pytest.raises(TaskFormatError, match="no convex hulls"):
        TaskBundle.load(broken)

    # A folder copied over an older build keeps that build's extra hull, a part of the old object.
    fresh()
    hulls = sorted((broken / "collision").glob("hull_*.obj"))
    (broken / "collision" / f"hull_{len(hulls):02d}.obj").write_bytes(hulls[0].read_bytes())
    with pytest.raises(TaskFormatError, match=f"task.json names {len(hulls)} convex hulls, the folder holds {len(hulls) + 1}"):
        TaskBundle.load(broken)


def test_save_replaces_atomically(bundle, tmp_path, monkeypatch):
    target = tmp_path / "t"
    bundle.save(target)
    before = sorted(p.name for p in target.rglob("*"))

    def fail(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr("pathlib.Path.write_bytes", fail)
    with pytest.raises(OSError):
        bundle.save(target)
    assert sorted(p.name for p in target.rglob("*")) == before
    assert [p.name for p in tmp_path.iterdir()] == ["t"]


def test_grip_targets_round_trip_and_leave_bundles_without_them_unchanged(tmp_path):
    from zerohoi_env import hands
    from zerohoi_env.tasks import TaskBundle, TaskFormatError, load_task

    bundle = load_task("BoxHold")
    assert bundle.grip is None
    # Without grip targets the fingers track the reference's own: BoxHold carries on straight fingers.
    np.testing.assert_array_equal(bundle.finger_targets, np.tile([1.0, 0.0, 0.0, 0.0], (bundle.reference.num_frames, 30, 1)))
    squeeze = hands.angles_to_hand_rot(np.full((bundle.reference.num_frames, hands.NUM_FINGER_DOFS), 0.4))
    bundle.grip = squeeze
    loaded = TaskBundle.load(bundle.save(tmp_path / "BoxHold"))
    np.testing.assert_allclose(loaded.finger_targets, squeeze, atol=1e-7)
    assert loaded.content_hash() == bundle.content_hash() != load_task("BoxHold").content_hash()
    (tmp_path / "BoxHold" / "grip.npz").write_bytes(b"not a zip")
    with pytest.raises(TaskFormatError, match="grip.npz"):
        TaskBundle.load(tmp_path / "BoxHold")


def test_drive_or_reference_round_trip_alone_and_reach_the_env_residual_base(tmp_path):
    import dataclasses

    import gymnasium as gym

    from zerohoi_env import rotations as rot
    from zerohoi_env.envs.registration import track_id
    from zerohoi_env.sim.reference import local_rot_to_hinges
    from zerohoi_env.skeleton import R_ELBOW
    from zerohoi_env.tasks import load_task

    bundle = load_task("BoxHold")
    assert bundle.drive is None and bundle.drive_or_reference is bundle.reference
    # The drive bends the right elbow 0.2 rad further about its local x axis on every frame.
    drive = np.array(bundle.reference.local_rot, dtype=np.float64)
    drive[:, R_ELBOW] = rot.multiply(drive[:, R_ELBOW], rot.from_axis_angle(np.array([0.2, 0.0, 0.0])))
    pressed = dataclasses.replace(bundle, drive=bundle.reference.replace(local_rot=drive))
    loaded = TaskBundle.load(pressed.save(tmp_path / "BoxHold"))
    assert (tmp_path / "BoxHold" / "drive.npz").is_file() and loaded.grip is None
    np.testing.assert_allclose(loaded.drive_or_reference.local_rot, drive, atol=1e-6)
    assert loaded.content_hash() == pressed.content_hash() != bundle.content_hash()

    def base(b):
        env = gym.make(track_id(0), task=b).unwrapped  # v0: the residual base without feedforward
        env.reset(seed=0)
        return env._base[:, :69].copy(), env.ref.hinge.copy(), env.data.qpos[env.sim.hinge_qpos].copy()

    base0, shown0, start0 = base(bundle)
    base1, shown1, start1 = base(loaded)
    np.testing.assert_allclose(shown1, shown0, atol=1e-6)  # the observed reference is the shown one
    # Hinge columns of the right elbow (body R_ELBOW: columns 3 (R_ELBOW - 1) .. + 3), moved by the
    # drive's Euler angles, and nothing else.
    cols = slice(3 * (R_ELBOW - 1), 3 * R_ELBOW)
    want = local_rot_to_hinges(drive)[:, cols] - local_rot_to_hinges(bundle.reference.local_rot)[:, cols]
    np.testing.assert_allclose((base1 - base0)[:, cols], want, atol=1e-5)
    others = np.ones(69, bool)
    others[cols] = False
    np.testing.assert_allclose((base1 - base0)[:, others], 0.0, atol=1e-5)
    # The episode starts in the driven pose (the elbow bent as the targets have it), not the shown one.
    np.testing.assert_allclose(start0, shown0[0], atol=1e-9)
    np.testing.assert_allclose(start1[cols] - shown1[0, cols], want[0], atol=1e-5)
    np.testing.assert_allclose(start1[others], shown1[0, others], atol=1e-9)
    with pytest.raises(TaskFormatError, match="drive.npz: expected 90 frames"):
        dataclasses.replace(bundle, drive=bundle.reference.slice(0, 20))
    with pytest.raises(TaskFormatError, match="drive.npz: object_pos differs"):
        dataclasses.replace(bundle, drive=bundle.reference.replace(object_pos=bundle.reference.object_pos + 0.01))


def _textured(bundle):
    """The bundle with a UV texture on its object: a 3 x 5 image, UVs from each corner's x, y."""
    from zerohoi_env import objects
    from zerohoi_env.tasks import make_bundle

    mesh = bundle.object_mesh.copy()
    image = np.arange(45, dtype=np.uint8).reshape(3, 5, 3) * 5
    corners = mesh.vertices[mesh.faces]
    mesh.metadata[objects.TEXTURE_KEY] = objects.FaceTexture(image, corners[..., :2] * 2.0 + 0.5)
    return make_bundle(
        bundle.name, bundle.prompt, bundle.reference, mesh, bundle.object_category, bundle.contact, bundle.separate, bundle.hand_contact
    )


def test_texture_round_trips_through_the_bundle_as_obj_mtl_png(bundle, tmp_path):
    import trimesh

    from zerohoi_env import objects

    textured = _textured(bundle)
    path = textured.save(tmp_path / "Textured")
    assert {"object.mtl", "texture.png"} <= {p.name for p in path.iterdir()}
    loaded = TaskBundle.load(path)
    want, got = objects.mesh_texture(textured.object_mesh), objects.mesh_texture(loaded.object_mesh)
    np.testing.assert_array_equal(got.image, want.image)
    np.testing.assert_allclose(got.face_uv, want.face_uv, atol=1e-6)
    # the vertices stay shared across the seams: same solid, same vertex order
    np.testing.assert_allclose(loaded.object_mesh.vertices, textured.object_mesh.vertices, atol=1e-6)
    np.testing.assert_array_equal(loaded.object_mesh.faces, textured.object_mesh.faces)
    assert loaded.content_hash() == textured.content_hash() != bundle.content_hash()
    # other tools read the same files as a textured OBJ
    other = trimesh.load(path / "object.obj", force="mesh")
    assert other.visual.kind == "texture" and np.asarray(other.visual.material.image).shape == (3, 5, 3)


def test_bundle_without_texture_has_no_texture_files(bundle, tmp_path):
    from zerohoi_env import objects

    assert not {"object.mtl", "texture.png"} & set(bundle.files())
    loaded = TaskBundle.load(bundle.save(tmp_path / "Plain"))
    assert objects.mesh_texture(loaded.object_mesh) is None
    assert loaded.content_hash() == bundle.content_hash()
    assert objects.mesh_texture(TaskBundle.load("BoxHold").object_mesh) is None  # shipped bundles load as before


@pytest.mark.parametrize("damage", ["missing", "corrupt"])
def test_broken_texture_file_is_a_task_format_error(bundle, tmp_path, damage):
    path = _textured(bundle).save(tmp_path / "Textured")
    if damage == "missing":
        (path / "texture.png").unlink()
    else:
        (path / "texture.png").write_bytes(b"not a png")
    with pytest.raises(TaskFormatError, match="texture.png"):
        TaskBundle.load(path)


def test_supports_round_trip_and_a_bundle_without_keeps_its_hash(bundle, tmp_path):
    import dataclasses

    from zerohoi_env.tasks import Support

    table = Support("table", (0.55, 0.0, 0.365), (0.3, 0.5, 0.365))
    assert table.top_m == pytest.approx(0.73)
    with_table = dataclasses.replace(bundle, supports=(table,))
    back = TaskBundle.load(with_table.save(tmp_path / "t"))
    assert back.supports == (table,) and back.content_hash() == with_table.content_hash() != bundle.content_hash()
    assert "supports" not in bundle.task_json()  # the shipped bundles' hashes stay as they were
    with pytest.raises(TaskFormatError, match=r"supports\[table\]: must stand on the floor"):
        Support("table", (0.5, 0.0, 0.5), (0.3, 0.5, 0.365))
    with pytest.raises(TaskFormatError, match=r"supports\[shelf\]: half_size_m must be positive"):
        Support("shelf", (0.5, 0.0, 0.0), (0.3, -0.5, 0.0))
    meta = json.loads((tmp_path / "t" / "task.json").read_text())
    meta["supports"] = [{"name": "table", "center_m": [0, 0]}]
    (tmp_path / "t" / "task.json").write_text(json.dumps(meta))
    with pytest.raises(TaskFormatError, match="supports: expected name, center_m and half_size_m"):
        TaskBundle.load(tmp_path / "t")
