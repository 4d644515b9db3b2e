"""``zerohoi view``: playable videos and contact sheets of a kinematic reference and a rollout."""

from __future__ import annotations

import cv2
import numpy as np

from baselines import view
from baselines.evaluate import evaluate
from zerohoi_env.cli import main
from zerohoi_env.tasks import load_task


def _frames_of(path) -> tuple[int, str, tuple[int, int]]:
    capture = cv2.VideoCapture(str(path))
    fourcc = int(capture.get(cv2.CAP_PROP_FOURCC)).to_bytes(4, "little").decode()
    size = (int(capture.get(cv2.CAP_PROP_FRAME_WIDTH)), int(capture.get(cv2.CAP_PROP_FRAME_HEIGHT)))
    count = 0
    while capture.read()[0]:
        count += 1
    return count, fourcc, size


def test_reference_video_and_sheet(tmp_path, capsys):
    reference = load_task("BoxHold").reference
    video, sheet = tmp_path / "ref.mp4", tmp_path / "ref.png"
    assert main(["view", "BoxHold", "--out", str(video), "--size", "160x120", "--camera", "front"]) == 0
    assert _frames_of(video) == (reference.num_frames, "h264", (160, 120))  # H.264, every frame
    assert main(["view", "BoxHold", "--out", str(sheet), "--size", "160x120", "--frames", "6"]) == 0
    image = cv2.imread(str(sheet))
    assert image.shape == (2 * 120, 4 * 160, 3)  # 6 tiles, 4 a row
    assert "wrote" in capsys.readouterr().out
    assert main(["view", "BoxHold", "--out", str(sheet)]) == 2  # taken, no --overwrite


def test_rollout_sheet_with_the_reference_ghost(tmp_path):
    res = evaluate("BoxHold", "pd-playback")
    motion_path = res.motion.save(tmp_path / "roll.npz")
    scene = view.load_scene(str(motion_path))
    assert scene.bundle.name == "BoxHold"  # found from the motion's own meta
    plain = view.render_frames(scene, 96, 72, "side", ghost=False, frames=[40])[0]
    ghosted = view.render_frames(scene, 96, 72, "side", ghost=True, frames=[40])[0]
    # The ghost is green and translucent: it changes pixels, and where it does they turn greener.
    changed = np.any(plain != ghosted, axis=2)
    assert changed.mean() > 0.01
    diff = ghosted[changed].astype(int) - plain[changed].astype(int)
    assert np.mean(diff[:, 1] - diff[:, 0]) > 0
    video = tmp_path / "roll.mp4"
    assert main(["view", str(motion_path), "--reference", "--out", str(video), "--size", "96x72"]) == 0
    assert _frames_of(video)[0] == res.motion.num_frames


def test_cameras_keep_every_joint_in_the_picture():
    reference = load_task("BoxHold").reference
    scene = view.load_scene("BoxHold")
    for preset in view.CAMERAS:
        # Every body is drawn: a pixel of the body colour lies inside the frame on each side of the centre.
        image = view.render_frames(scene, 96, 72, preset, frames=[0])[0]
        border = np.concatenate([image[0], image[-1], image[:, 0], image[:, -1]])
        background = np.median(border, axis=0)
        assert np.abs(image.astype(int) - background).sum(axis=2).max() > 60, preset
    setup = view.camera_for(reference, scene.bundle, "front", 45.0, 4 / 3)
    spread = np.linalg.norm(reference.joints.reshape(-1, 3) - setup["lookat"], axis=1).max()
    assert setup["distance"] * np.sin(np.radians(22.5)) > spread  # the whole body fits the vertical field of view
