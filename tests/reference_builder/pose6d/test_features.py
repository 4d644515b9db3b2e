"""Feature backends: SIFT matching, DINOv2 loading from a local folder, and mutual NN."""

import numpy as np
import pytest

from reference_builder.pose6d.features import Dinov2Backend, FeatureBackendError, SiftBackend, make_backend, mutual_nearest_neighbours


def test_mutual_nearest_neighbours_by_hand():
    a = np.array([[0.0, 0.0], [1.0, 0.0], [5.0, 5.0]])
    b = np.array([[0.1, 0.0], [0.9, 0.1], [0.2, 0.1]])
    pairs = mutual_nearest_neighbours(a, b, ratio=1.0)
    # a0 -> b0 and b0 -> a0; a1 -> b1 and b1 -> a1; a2 -> b1 but b1 prefers a1; b2 -> a0 but a0 prefers b0
    assert sorted(map(tuple, pairs)) == [(0, 0), (1, 1)]
    assert len(mutual_nearest_neighbours(np.zeros((0, 2)), b)) == 0


def test_sift_finds_a_shifted_texture():
    rng = np.random.default_rng(0)
    img = (rng.uniform(size=(24, 24, 3)) * 255).astype(np.uint8)
    img = np.kron(img, np.ones((5, 5, 1), np.uint8))  # 120 px blocky texture
    shifted = np.roll(img, (7, 4), axis=(0, 1))
    sift = SiftBackend()
    mask = np.ones(img.shape[:2], bool)
    fa, fb = sift.extract(img, mask), sift.extract(shifted, mask)
    pairs = mutual_nearest_neighbours(fa.descriptors, fb.descriptors)
    inner = (fa.keypoints[pairs[:, 0]] > 15).all(1) & (fa.keypoints[pairs[:, 0]] < 100).all(1)
    d = fb.keypoints[pairs[inner, 1]] - fa.keypoints[pairs[inner, 0]]
    assert inner.sum() >= 10
    assert np.median(np.linalg.norm(d - [4.0, 7.0], axis=1)) < 0.5
    assert sift.global_descriptor(img, mask).shape == (128,)


def test_dinov2_backend_fails_clearly_without_a_checkpoint(tmp_path):
    with pytest.raises(FeatureBackendError, match="does not exist"):
        Dinov2Backend(tmp_path / "missing")
    with pytest.raises(FeatureBackendError, match="config.json"):
        Dinov2Backend(tmp_path)
    with pytest.raises(FeatureBackendError):
        make_backend("dinov2", None)
    with pytest.raises(ValueError, match="feature backend"):
        make_backend("orb")


def test_dinov2_backend_loads_a_local_checkpoint_of_the_real_architecture(tmp_path):
    transformers = pytest.importorskip("transformers", reason="the optional DINOv2 backend needs transformers")
    import torch

    torch.manual_seed(0)
    cfg = transformers.Dinov2Config(
        hidden_size=32, num_hidden_layers=2, num_attention_heads=2, intermediate_size=64, patch_size=14, image_size=56
    )
    transformers.Dinov2Model(cfg).save_pretrained(tmp_path)
    backend = Dinov2Backend(tmp_path, image_size=56)
    rgb = (np.random.default_rng(0).uniform(size=(80, 80, 3)) * 255).astype(np.uint8)
    mask = np.zeros((80, 80), bool)
    mask[:40] = True  # the top half: the top 2 of 4 patch rows
    f = backend.extract(rgb, mask)
    assert f.descriptors.shape == (8, 32)
    assert (f.keypoints[:, 1] < 40).all()
    np.testing.assert_allclose(np.linalg.norm(f.descriptors, axis=1), 1.0, atol=1e-5)
    g = backend.global_descriptor(rgb, mask)
    assert g.shape == (32,) and abs(np.linalg.norm(g) - 1.0) < 1e-5
    # the same image matches itself patch for patch
    pairs = mutual_nearest_neighbours(f.descriptors, f.descriptors)
    assert (pairs[:, 0] == pairs[:, 1]).all() and len(pairs) == 8
