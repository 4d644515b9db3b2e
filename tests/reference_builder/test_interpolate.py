"""Interpolation hits every milestone exactly, keeps held objects attached, and foot locking
lowers the reference's own FS."""

import numpy as np
import pytest

import metrics
from reference_builder import interpolate as interp
from reference_builder import primitives
from reference_builder.templates import make_template
from zerohoi_env import rotations as rot
from zerohoi_env.skeleton import forward_kinematics


@pytest.fixture(scope="module")
def walk():
    mesh = make_template("box", max_edge_m=0.1)
    return primitives.generate("carry", "box", mesh.metadata["frame_offset_m"], mesh.metadata["size_m"], True, True, duration_s=3.0).motion


def _noisy_keys(m, frames, scale=0.05, seed=0):
    rng = np.random.default_rng(seed)
    aa = rng.normal(scale=scale, size=(len(frames), 24, 3))
    return rot.normalize(rot.multiply(m.local_rot[frames], rot.from_axis_angle(aa)))


def test_slerp_keys_between_two_rotations_is_the_halfway_rotation():
    keys = rot.from_axis_angle(np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 1.0]]))
    out = interp.slerp_keys(np.array([0, 10]), keys, 11)
    assert rot.angle_between(out[5], rot.from_axis_angle(np.array([0.0, 0.0, 0.5]))) < 1e-12
    assert np.array_equal(out[0], keys[0]) and np.array_equal(out[10], keys[1])


@pytest.mark.parametrize("with_prior", [True, False])
def test_interpolation_hits_every_milestone_exactly(walk, with_prior):
    frames = np.array([0, 13, 40, 71, 89])
    keys = _noisy_keys(walk, frames)
    root_keys = walk.root_pos[frames] + 0.01
    root, local = interp.interpolate_human(frames, root_keys, keys, walk.num_frames, prior=walk if with_prior else None)
    assert np.abs(local[frames] - keys).max() < 1e-12 and np.abs(root[frames] - root_keys).max() < 1e-12
    assert np.allclose(np.linalg.norm(local, axis=-1), 1.0)


def test_residual_interpolation_of_the_prior_itself_is_the_prior(walk):
    frames = np.array([0, 30, 60, 89])
    root, local = interp.interpolate_human(frames, walk.root_pos[frames], walk.local_rot[frames], walk.num_frames, prior=walk)
    assert np.abs(root - walk.root_pos).max() < 1e-12
    assert rot.angle_between(local, walk.local_rot).max() < 1e-6


def test_held_object_stays_attached_between_milestones(walk):
    frames = np.array([0, 45, 89])
    joints, grot = walk.joints, walk.global_rot
    pos, q = interp.interpolate_object(frames, walk.object_pos[frames], walk.object_rot[frames], joints, grot, (0, 1))
    # The primitive's object moves rigidly with both hands, so attachment reproduces it everywhere.
    assert np.abs(pos - walk.object_pos).max() < 2e-3
    assert np.degrees(rot.angle_between(q, walk.object_rot)).max() < 0.5
    free_pos, _ = interp.interpolate_object(frames, walk.object_pos[frames], walk.object_rot[frames], joints, grot, ())
    assert np.array_equal(free_pos[frames], walk.object_pos[frames])


def test_foot_locking_lowers_foot_sliding_of_a_noisy_reference(walk):
    frames = np.linspace(0, walk.num_frames - 1, 8).round().astype(int)
    root, local = interp.interpolate_human(frames, walk.root_pos[frames], _noisy_keys(walk, frames), walk.num_frames, prior=walk)
    before = metrics.foot_sliding(forward_kinematics(root, local)[0], 30.0)
    locked, summary = interp.lock_feet(root, local, 30.0)
    after = metrics.foot_sliding(forward_kinematics(root, locked)[0], 30.0)
    assert summary["left"]["stance_phases"] >= 2 and summary["right"]["stance_phases"] >= 2
    assert after < 0.5 * before
    # Only the legs change.
    upper = [3, 6, 9, 12, 13, 14, 15, 16, 17, 18, 19, 20, 21]
    assert np.array_equal(locked[:, upper], local[:, upper])


def test_bad_milestone_frames():
    with pytest.raises(interp.InterpolationError, match="increase"):
        interp.interpolate_human(np.array([0, 5, 3]), np.zeros((3, 3)), rot.identity((3, 24)), 10)
