"""Feature backends for the correspondence stage: OpenCV SIFT (offline default) and DINOv2.

A backend turns an RGB crop and its mask into keypoints (N,2) in crop pixels with descriptors
(N,D), and into one global descriptor for the view selector. Matching is mutual nearest neighbour
(bidirectional), as in the paper.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Protocol

import cv2
import numpy as np

FEATURE_BACKENDS = ("sift", "dinov2")


class FeatureBackendError(RuntimeError):
    """A feature backend cannot be constructed (missing package or checkpoint)."""


@dataclass
class Features:
    keypoints: np.ndarray  # (N,2) float pixels (x, y) in the image given
    descriptors: np.ndarray  # (N,D) float32


class FeatureBackend(Protocol):
    name: str

    def extract(self, rgb: np.ndarray, mask: np.ndarray) -> Features: ...

    def global_descriptor(self, rgb: np.ndarray, mask: np.ndarray) -> np.ndarray: ...


class SiftBackend:
    """OpenCV SIFT keypoints inside the mask (RootSIFT-normalised descriptors)."""

    name = "sift"

    def __init__(self, max_features: int = 500, contrast_threshold: float = 0.02):
        self._sift = cv2.SIFT_create(nfeatures=max_features, contrastThreshold=contrast_threshold)

    def extract(self, rgb: np.ndarray, mask: np.ndarray) -> Features:
        gray = cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2GRAY)
        m = (np.asarray(mask) > 0).astype(np.uint8) * 255
        kps, desc = self._sift.detectAndCompute(gray, m)
        if desc is None or not kps:
            return Features(np.zeros((0, 2)), np.zeros((0, 128), np.float32))
        desc = desc / np.maximum(desc.sum(1, keepdims=True), 1e-9)
        desc = np.sqrt(desc).astype(np.float32)  # RootSIFT: Hellinger kernel as a dot product
        return Features(np.array([k.pt for k in kps], dtype=np.float64), desc)

    def global_descriptor(self, rgb: np.ndarray, mask: np.ndarray) -> np.ndarray:
        """A colour-free bag of gradient orientations: the mean RootSIFT descriptor in the mask."""
        f = self.extract(rgb, mask)
        if len(f.descriptors) == 0:
            return np.zeros(128, np.float32)
        g = f.descriptors.mean(0)
        return g / max(float(np.linalg.norm(g)), 1e-9)


class Dinov2Backend:
    """DINOv2 patch tokens as dense descriptors and the CLS token as the global one.

    Loads a Hugging Face ``Dinov2Model`` from a local checkpoint folder (``config.json`` plus
    weights); nothing is downloaded. Keypoints are the centres of the patches inside the mask.
    """

    name = "dinov2"

    def __init__(self, checkpoint_dir: str | os.PathLike, image_size: int = 224, device: str = "cpu"):
        path = os.fspath(checkpoint_dir) if checkpoint_dir else ""
        if not path or not os.path.isdir(path):
            raise FeatureBackendError(
                f"DINOv2 backend: checkpoint folder {path!r} does not exist; download a DINOv2 "
                "checkpoint (e.g. facebook/dinov2-small) on a machine with internet and pass its folder "
                "as Pose6DConfig.dinov2_checkpoint"
            )
        if not os.path.isfile(os.path.join(path, "config.json")):
            raise FeatureBackendError(f"DINOv2 backend: {path!r} holds no config.json (not a Hugging Face checkpoint)")
        try:
            import torch
            from transformers import Dinov2Model
        except ImportError as exc:
            raise FeatureBackendError("DINOv2 backend needs the 'transformers' package: pip install transformers") from exc
        self._torch = torch
        self.model = Dinov2Model.from_pretrained(path, local_files_only=True).to(device).eval()
        self.patch = int(self.model.config.patch_size)
        self.image_size = int(image_size) // self.patch * self.patch
        self.device = device
        self._mean = np.array([0.485, 0.456, 0.406], dtype=np.float32)
        self._std = np.array([0.229, 0.224, 0.225], dtype=np.float32)

    def _tokens(self, rgb: np.ndarray) -> tuple[np.ndarray, np.ndarray, float, float]:
        h, w = rgb.shape[:2]
        img = cv2.resize(rgb, (self.image_size, self.image_size), interpolation=cv2.INTER_AREA)
        x = (img.astype(np.float32) / 255.0 - self._mean) / self._std
        t = self._torch.from_numpy(x.transpose(2, 0, 1)[None].copy()).to(self.device)
        with self._torch.no_grad():
            out = self.model(pixel_values=t).last_hidden_state[0].cpu().numpy()
        return out[0], out[1:], w / self.image_size, h / self.image_size

    def extract(self, rgb: np.ndarray, mask: np.ndarray) -> Features:
        _, patches, sx, sy = self._tokens(rgb)
        n = self.image_size // self.patch
        centres = (np.stack(np.meshgrid(np.arange(n), np.arange(n), indexing="xy"), -1).reshape(-1, 2) + 0.5) * self.patch
        pts = centres * [sx, sy] - 0.5
        m = np.asarray(mask) > 0
        xi = np.clip(np.round(pts[:, 0]).astype(int), 0, m.shape[1] - 1)
        yi = np.clip(np.round(pts[:, 1]).astype(int), 0, m.shape[0] - 1)
        keep = m[yi, xi]
        desc = patches[keep]
        desc = desc / np.maximum(np.linalg.norm(desc, axis=1, keepdims=True), 1e-9)
        return Features(pts[keep], desc.astype(np.float32))

    def global_descriptor(self, rgb: np.ndarray, mask: np.ndarray) -> np.ndarray:
        cls, _, _, _ = self._tokens(rgb)
        return cls / max(float(np.linalg.norm(cls)), 1e-9)


def make_backend(name: str, dinov2_checkpoint: str | None = None) -> FeatureBackend:
    if name == "sift":
        return SiftBackend()
    if name == "dinov2":
        return Dinov2Backend(dinov2_checkpoint or "")
    raise ValueError(f"unknown feature backend {name!r}; choose one of {FEATURE_BACKENDS}")


def mutual_nearest_neighbours(a: np.ndarray, b: np.ndarray, ratio: float = 0.9) -> np.ndarray:
    """(M,2) index pairs (i in a, j in b) that are each other's nearest neighbour (L2).

    ``ratio`` < 1 also applies Lowe's test on the a -> b side (distance to the best over the second).
    """
    if len(a) == 0 or len(b) == 0:
        return np.zeros((0, 2), dtype=np.int64)
    d2 = (np.sum(a * a, 1)[:, None] + np.sum(b * b, 1)[None] - 2.0 * a @ b.T).clip(min=0.0)
    ab = d2.argmin(1)
    ba = d2.argmin(0)
    i = np.arange(len(a))
    keep = ba[ab] == i
    if ratio < 1.0 and d2.shape[1] > 1:
        part = np.partition(d2, 1, axis=1)
        keep &= np.sqrt(part[:, 0]) <= ratio * np.sqrt(part[:, 1])
    return np.stack([i[keep], ab[keep]], axis=1)
