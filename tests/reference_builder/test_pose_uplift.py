"""Pose uplift: rendered keypoints of a known pose uplift to that pose; keypoint JSON import."""

import json

import numpy as np
import pytest

from reference_builder import milestones2d, pose_uplift, primitives
from reference_builder.templates import make_template
from zerohoi_env import rotations as rot
from zerohoi_env import skeleton_torch
from zerohoi_env.skeleton import forward_kinematics


def test_rendered_keypoints_of_a_known_pose_uplift_to_it_within_2cm():
    mesh = make_template("box", max_edge_m=0.1)
    prior = primitives.generate("stand_hold", "box", mesh.metadata["frame_offset_m"], mesh.metadata["size_m"], True, True).motion
    frames = np.array([0, 45, 89])
    rng = np.random.default_rng(3)
    aa = rng.normal(scale=0.12, size=(3, 24, 3))
    aa[:, 0] = 0.0
    true_rot = rot.multiply(prior.local_rot[frames], rot.from_axis_angle(aa))  # the "image" pose
    roots = prior.root_pos[frames]
    true_joints = forward_kinematics(roots, true_rot)[0]
    cams = milestones2d.standard_cameras(roots, prior.local_rot[0, 0], 256)
    kp = np.stack([c.project(j)[0] for c, j in zip(cams, true_joints)])
    start_mpjpe = np.linalg.norm(forward_kinematics(roots, prior.local_rot[frames])[0] - true_joints, axis=-1).mean()
    res = pose_uplift.uplift(kp, np.ones((3, 24)), cams, roots, prior.local_rot[frames], pose_uplift.UpliftConfig(iterations=300))
    fit_joints = forward_kinematics(roots, res.local_rot)[0]
    mpjpe = np.linalg.norm(fit_joints - true_joints, axis=-1).mean()
    assert start_mpjpe > 0.04 and mpjpe < 0.02
    assert res.reprojection_px.max() < 1.0 < res.initial_reprojection_px.min()


def test_torch_fk_matches_numpy_fk():
    import torch

    rng = np.random.default_rng(0)
    q = rot.normalize(rng.normal(size=(2, 24, 4)))
    root = rng.normal(size=(2, 3))
    ours = skeleton_torch.forward_kinematics(torch.as_tensor(root), torch.as_tensor(rot.to_matrix(q))).numpy()
    assert np.abs(ours - forward_kinematics(root, q)[0]).max() < 1e-12


def test_coco_and_openpose_json_import(tmp_path):
    coco = np.arange(17 * 3, dtype=float).reshape(17, 3)
    coco[:, 2] = 0.8
    path = tmp_path / "kp.json"
    path.write_text(json.dumps({"layout": "coco17", "frames": [{"keypoints": coco.tolist()}] * 2}))
    kp, conf = pose_uplift.load_keypoint_json(path, expected=2)
    assert kp.shape == (2, 24, 2)
    assert np.array_equal(kp[0, 20], coco[9, :2]) and conf[0, 20] == pytest.approx(0.8)  # left wrist
    assert conf[0, 15] == pytest.approx(0.8 * 0.3) and conf[0, 3] == 0.0  # nose ~ head; no torso keypoint
    body25 = np.ones((25, 3))
    body25[4] = (10.0, 20.0, 0.9)
    op = tmp_path / "op.json"
    op.write_text(json.dumps([{"people": [{"pose_keypoints_2d": body25.ravel().tolist()}]}]))
    kp, conf = pose_uplift.load_keypoint_json(op)
    assert np.array_equal(kp[0, 21], [10.0, 20.0]) and conf[0, 21] == pytest.approx(0.9)  # right wrist
    with pytest.raises(pose_uplift.UpliftError, match="2 frames of keypoints for 3"):
        pose_uplift.load_keypoint_json(path, expected=3)
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(pose_uplift.UpliftError, match="invalid JSON"):
        pose_uplift.load_keypoint_json(bad)
