"""The built-in suite ships as buildable, loadable, small bundles of the paper's prompts."""

import numpy as np
import pytest
import trimesh

from reference_builder.suite import SUITE
from zerohoi_env import hands
from zerohoi_env import rotations as rot
from zerohoi_env.tasks import TaskBundle, builtin_tasks_dir


def test_suite_has_the_papers_prompts():
    prompts = set(SUITE.values())
    for text in (
        "a man is playing the guitar",
        "a man is lifting a barbell with both hands",
        "a man is walking forward with an umbrella in his right hand",
        "a man is holding a microphone in his right hand and speaking",
        "a man gradually sits down on a chair",
        "a man is raising a wooden box above his head",
    ):
        assert text in prompts
    objects = " ".join(prompts)
    for obj in ("flag", "mop", "camera", "volleyball", "yoga ball"):
        assert obj in objects
    assert "BoxHold" not in SUITE  # the foundation's smoke task


@pytest.mark.parametrize("name", sorted(SUITE))
def test_every_suite_bundle_loads(name):
    b = TaskBundle.load(name)
    assert b.name == name and b.prompt == SUITE[name]
    assert 60 <= b.reference.num_frames <= 120 and b.reference.fps == 30.0
    assert 1 <= len(b.collision) <= 12 and b.object_mesh.is_watertight
    assert b.provenance["seed"] == 0 and "self-consistency" in b.provenance["note"]
    assert np.all(b.reference.joints[:, [7, 8], 2] > 0.05)  # feet on, not in, the floor
    assert b.provenance["checks"]["FS"] < 1.0


@pytest.mark.parametrize("name", sorted(SUITE))
def test_every_suite_reference_keeps_its_fingers_out_of_the_object(name):
    # The hands issue's rule for a grasp: each finger touches (-2 to +5 mm) but never goes through
    # the object. The shown reference is checked (the drive presses in by design), on every 15th
    # frame, with trimesh's signed distance (positive inside), not the builder's own.
    b = TaskBundle.load(name)
    r = b.reference
    wrists = list(hands.WRIST_BODIES)
    deepest = -np.inf  # the deepest any capsule goes over the checked frames (m, positive inside)
    for t in range(0, r.num_frames, 15):
        pose = np.eye(4)
        pose[:3, :3], pose[:3, 3] = rot.to_matrix(r.object_rot[t]), r.object_pos[t]
        mesh = b.object_mesh.copy().apply_transform(pose)
        a, e, radius = hands.finger_capsules(r.joints[t, wrists], r.global_rot[t, wrists], r.hand_rot_or_relaxed[t])
        points = a[:, None] + np.linspace(0.0, 1.0, 6)[None, :, None] * (e - a)[:, None]
        near = np.linalg.norm(points - mesh.bounding_sphere.primitive.center, axis=-1) < mesh.bounding_sphere.primitive.radius + 0.02
        if not near.any():
            continue
        inside = np.full(points.shape[:2], -np.inf)
        inside[near] = trimesh.proximity.signed_distance(mesh, points[near])
        deepest = max(deepest, float((inside.max(axis=1) + radius).max()))
    assert deepest <= 0.002  # no finger capsule more than 2 mm inside


def test_suite_is_small():
    root = builtin_tasks_dir()
    total = sum(p.stat().st_size for name in SUITE for p in (root / name).rglob("*") if p.is_file())
    assert total < 20 * 1024 * 1024
