"""The soft rasteriser: its gradients against finite differences, its limit against the hard one."""

import numpy as np
import torch
import trimesh

from reference_builder.pose6d.softras import SoftRasterizer
from reference_builder.raster import Camera, RenderMesh, render


def _tetra():
    # asymmetric, so that no pixel centre is equidistant from two edges (a tie has no gradient)
    v = np.array([[0.0, 0.01, 0.0], [0.3, 0.0, 0.05], [0.02, 0.27, 0.08], [0.1, 0.13, 0.3]]) + [-0.1, -0.1, 1.5]
    f = trimesh.Trimesh(v, [[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2]], process=True).faces
    return v, np.asarray(f)


def test_gradients_match_finite_differences():
    v, f = _tetra()
    raster = SoftRasterizer(16, 16, sigma_px2=1.0, gamma_m=0.05, cull_back=False)
    weights_s = torch.as_tensor(np.random.default_rng(0).uniform(size=(16, 16)))
    weights_d = torch.as_tensor(np.random.default_rng(1).uniform(size=(16, 16)))
    faces = torch.as_tensor(f)

    def fn(verts):
        out = raster(verts, faces, 40.0, 40.0, 8.0, 8.0)
        return (out.silhouette * weights_s).sum() + (out.depth * weights_d).sum()

    verts = torch.as_tensor(v, dtype=torch.float64).requires_grad_(True)
    assert torch.autograd.gradcheck(fn, (verts,), eps=1e-6, atol=1e-4, rtol=1e-3)


def test_soft_silhouette_and_depth_approach_the_hard_render():
    sphere = trimesh.creation.icosphere(subdivisions=3, radius=0.3)
    v = sphere.vertices + [0.0, 0.0, 2.0]
    cam = Camera(width=64, height=64, fx=90.0, fy=90.0, cx=32.0, cy=32.0)
    hard = render([RenderMesh(v, sphere.faces)], cam)
    m = hard.label > 0
    ious = []
    for sigma in (1.0, 0.1):
        out = SoftRasterizer(64, 64, sigma_px2=sigma)(torch.as_tensor(v), torch.as_tensor(sphere.faces), 90.0, 90.0, 32.0, 32.0)
        soft = out.silhouette.numpy() > 0.5
        ious.append((soft & m).sum() / (soft | m).sum())
    assert ious[1] > 0.95 and ious[1] > ious[0]  # sharper edges converge to the hard silhouette
    err = np.abs(out.depth.numpy()[m] - hard.depth[m])
    assert np.median(err) < 2e-3
    # the depth it reports is the near surface (1.7 m at the centre), not the far one (2.3 m)
    assert abs(out.depth[32, 32].item() - 1.7) < 0.01


def test_adam_matches_the_published_update_on_a_quadratic():
    from reference_builder.pose6d.refine import _Adam

    x = torch.tensor([1.0, -2.0], requires_grad=True)
    opt = _Adam([x], lr=0.1)
    (x * x).sum().backward()
    opt.step()
    # first Adam step: m_hat = g, v_hat = g^2, so the step is lr * sign(g) (up to eps)
    torch.testing.assert_close(x.detach(), torch.tensor([0.9, -1.9]))
    for _ in range(300):
        opt.zero_grad()
        (x * x).sum().backward()
        opt.step()
    assert float(x.detach().abs().max()) < 0.05
