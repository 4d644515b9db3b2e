"""Differentiable forward kinematics of :mod:`zerohoi_env.skeleton` in torch, for the fits that
optimise rotations (pose uplift, retargeting IK). Kept apart so that the core never imports torch;
torch is imported by the functions, on first use."""

from __future__ import annotations

from zerohoi_env.skeleton import NUM_BODIES, PARENTS, REST_OFFSETS


def axis_angle_to_matrix(aa):
    """Rodrigues' formula, (..., 3) axis-angle radians -> (..., 3, 3) rotation matrices, smooth at zero."""
    import torch

    theta = torch.sqrt((aa * aa).sum(-1, keepdim=True) + 1e-12)
    k = aa / theta
    kx, ky, kz = k.unbind(-1)
    zero = torch.zeros_like(kx)
    kmat = torch.stack([zero, -kz, ky, kz, zero, -kx, -ky, kx, zero], dim=-1).reshape(aa.shape[:-1] + (3, 3))
    eye = torch.eye(3, dtype=aa.dtype).expand(kmat.shape)
    s = torch.sin(theta)[..., None]
    c = torch.cos(theta)[..., None]
    return eye + s * kmat + (1 - c) * (kmat @ kmat)


def forward_kinematics(root_pos, local_mats):
    """Joint positions (K, 24, 3) from root positions (K, 3) and local rotation matrices (K, 24, 3, 3),
    the same tree and rest offsets as :func:`zerohoi_env.skeleton.forward_kinematics`."""
    import torch

    offsets = torch.as_tensor(REST_OFFSETS, dtype=local_mats.dtype)
    glob = [local_mats[:, 0]]
    joints = [root_pos]
    for b in range(1, NUM_BODIES):
        p = int(PARENTS[b])
        joints.append(joints[p] + (glob[p] @ offsets[b]))
        glob.append(glob[p] @ local_mats[:, b])
    return torch.stack(joints, dim=1)
