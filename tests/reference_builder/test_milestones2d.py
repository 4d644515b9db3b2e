"""2D milestones: the paper's standardised camera, rendered masks and keypoints, generator inputs."""

import json

import numpy as np
import pytest

from reference_builder import milestones2d as ms
from reference_builder import primitives
from reference_builder.templates import make_template
from zerohoi_env import rotations as rot


def test_standard_camera_keeps_root_depth_and_centre_and_faces_the_person():
    yaw = 0.7
    facing = rot.from_yaw(yaw)
    roots = np.array([[0.0, 0.0, 0.93], [1.0, 0.5, 0.9], [-2.0, 3.0, 0.6]])
    for cam, root in zip(ms.standard_cameras(roots, facing), roots):
        uv, depth = cam.project(root[None])
        assert depth[0] == pytest.approx(ms.ROOT_DEPTH_M)
        assert uv[0, 0] == pytest.approx(256.0)  # horizontally centred
        assert (cam.fx, cam.cx, cam.width) == (700.0, 256.0, 512)
        # The camera stands where the person faces in the first frame.
        heading = np.array([np.cos(yaw), np.sin(yaw), 0.0])
        assert np.allclose(cam.position_world - np.array([root[0], root[1], ms.CAMERA_HEIGHT_M]), ms.ROOT_DEPTH_M * heading)
    small = ms.standard_cameras(roots[:1], facing, 128)[0]
    assert (small.width, small.fx) == (128, 175.0)


def test_rendered_milestones_have_masks_depth_and_keypoints():
    mesh = make_template("wooden_box", max_edge_m=0.05)
    prior = primitives.generate("stand_hold", "wooden_box", mesh.metadata["frame_offset_m"], mesh.metadata["size_m"], True, True).motion
    frames = ms.milestone_frames(prior.num_frames, 3)
    assert frames.tolist() == [0, 44, 89]
    out = ms.RenderedMilestones(128).milestones(prior, mesh, frames)
    m = out[0]
    assert m.rgb.shape == (128, 128, 3) and m.human_mask.any() and m.object_mask.any()
    assert not (m.human_mask & m.object_mask).any()
    assert np.all(m.depth[m.object_mask] > 0) and np.all(m.depth[~(m.human_mask | m.object_mask)] == 0)
    uv, _ = m.camera.project(prior.joints[0])
    assert np.allclose(m.keypoints, uv)
    # The box is held in front of the chest: the chest joint (9) is hidden behind it, the head is seen.
    assert m.keypoint_conf[9] == 0.5 and m.keypoint_conf[15] == 1.0
    assert np.allclose(m.object_pose_gt[0], prior.object_pos[0])
    sheet = ms.contact_sheet(out, columns=2)
    assert sheet.shape == (256, 256, 3)


def test_milestone_count_is_checked():
    with pytest.raises(ms.MilestoneError, match="at least 2"):
        ms.milestone_frames(90, 1)
    with pytest.raises(ms.MilestoneError, match="only 5 frames"):
        ms.milestone_frames(5, 8)


def test_generator_inputs(tmp_path):
    import cv2

    with pytest.raises(ms.MilestoneError, match="no images"):
        ms.GeneratedMilestones(images=tmp_path, keypoints=tmp_path / "k.json")
    for i in range(5):
        cv2.imwrite(str(tmp_path / f"{i:03d}.png"), np.full((64, 64, 3), 40 * i, np.uint8))
    with pytest.raises(ms.MilestoneError, match="--keypoints"):
        ms.GeneratedMilestones(images=tmp_path)
    kp = tmp_path / "k.json"
    kp.write_text(json.dumps({"layout": "smpl24", "frames": [{"keypoints": [[32.0, 32.0]] * 24}] * 3}))
    mesh = make_template("box", max_edge_m=0.1)
    prior = primitives.generate("stand_hold", "box", mesh.metadata["frame_offset_m"], mesh.metadata["size_m"], True, True).motion
    got = ms.GeneratedMilestones(images=tmp_path, keypoints=kp).milestones(prior, mesh, ms.milestone_frames(90, 3))
    # Images 0, 2 and 4 of five, sampled uniformly.
    assert [int(g.rgb[0, 0, 0]) for g in got] == [0, 80, 160] and got[0].object_pose_gt is None
    video = tmp_path / "clip.avi"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), 10, (64, 64))
    for i in range(7):
        writer.write(np.full((64, 64, 3), 30 * i, np.uint8))
    writer.release()
    frames = ms.read_video_frames(video, 3)
    assert len(frames) == 3 and abs(int(frames[-1][0, 0, 0]) - 180) < 8
    with pytest.raises(ms.MilestoneError, match="cannot read the video"):
        ms.read_video_frames(tmp_path / "000.png", 3)
