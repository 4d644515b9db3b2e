"""The tracking env's per-step work after ``mj_step``, compiled with numba into one call.

``HOITrackEnv.step`` reads the simulator state, scores it and builds the observation. In numpy
that is some sixty small array operations; each costs a microsecond or two, more when
``mj_step`` has just evicted the interpreter's working set from the caches, which put the env's
Python overhead at 3.5 x Humanoid-v5's (133 against 38 us). Here the same work is one pass over
``data.xpos``/``xquat``/``xmat``/``cvel``/``qpos``/``qvel``/``sensordata``.

The arithmetic is :mod:`zerohoi_env.rewards`' (which stays the readable, documented definition of
every term) and the observation table of :class:`zerohoi_env.envs.track.HOITrackEnv`;
``tests/zerohoi_env/envs/test_kernel.py`` checks both against numpy re-implementations on simulated
states. The compiled code is cached in ``__pycache__`` (or numba's user cache, or
``NUMBA_CACHE_DIR``, when the package folder is read-only), so only the first process after an
install pays the compile (about 7 s); where no folder is writable each process compiles anew.

Conventions: the 25 *entities* are the 24 bodies (SMPL order) then the object; ``ids`` are their
MuJoCo body ids. ``xmat`` rows are MuJoCo's row-major world-from-body matrices.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from zerohoi_env.envs.constants import BODY_DEVIATION, FALL, OBJECT_DEVIATION, RUNNING, UNSTABLE


def _compiled(func):
    """``numba.njit`` with the on-disk cache where numba finds a writable cache folder (it raises
    at decoration time where it finds none), without it otherwise."""
    try:
        return njit(cache=True)(func)
    except RuntimeError:
        return njit(func)


class StepConstants(NamedTuple):
    """Everything fixed for an env's lifetime that the kernel reads (one argument, so the call
    from Python stays cheap)."""

    ids: np.ndarray  # (25,) int64 MuJoCo body ids of the entities
    key_rows: np.ndarray  # (6,) entity rows of key_body_pos then the object
    hand_bodies: np.ndarray  # (2, 2) entity rows of (L_Wrist, L_Hand), (R_Wrist, R_Hand)
    non_foot: np.ndarray  # (k,) entity rows the fall rule checks
    hinge_qpos: np.ndarray  # (n,) int64: the PD hinges, 69 (v0) or 111 (v1)
    hinge_dof: np.ndarray  # (n,) int64
    part_matrix: np.ndarray  # (P, 24) float64 labelled part x body
    part_separate: np.ndarray  # (P,) float64, 1.0 for "separate"
    lambdas: np.ndarray  # (2, 4) exponent weights: body, object x (pos, rot, vel, angvel)
    force_adr: int  # sensordata offset of the (24, 3) object-on-body forces
    floor_adr: int  # sensordata offset of the (24,) floor-contact flags
    fps: float
    last_frame: int
    action_weight: float
    acc_weight: float
    contact_weight: float
    contact_threshold_n: float
    termination_d2_m2: float
    termination_height_m: float
    object_termination_d2_m2: float
    max_abs_qacc: float


class Reference(NamedTuple):
    """Per-frame reference arrays, T frames."""

    state: np.ndarray  # (T, 75, 3) entity positions, then velocities, then angular velocities
    quat: np.ndarray  # (T, 25, 4) wxyz
    mats: np.ndarray  # (T, 2, 3, 3) root and object rotation matrices
    hinge: np.ndarray  # (T, n) rad


@_compiled
def set_targets(ctrl, action, base, scale):
    """``ctrl = base + scale * clip(action, -1, 1)``; returns ``||clip(action)||`` (for R_reg)."""
    sq = 0.0
    for i in range(ctrl.shape[0]):
        a = min(max(float(action[i]), -1.0), 1.0)
        ctrl[i] = base[i] + scale * a
        sq += a * a
    return math.sqrt(sq)


@_compiled
def _heading(obs, k, cos, sin, x, y, z):
    """Write the world vector (x, y, z) in the heading frame at ``obs[k:k + 3]``."""
    obs[k] = x * cos + y * sin
    obs[k + 1] = -x * sin + y * cos
    obs[k + 2] = z
    return k + 3


@_compiled
def observe(obs, c, ref, t, pos, vel, xmat, cvel, qpos, qvel, sensordata):
    """Fill ``obs`` (344 or 470,) float32 for frame ``t`` from the entity positions and velocities
    (25, 3); angular velocities, orientations and hinges are read from the MuJoCo arrays. The
    blocks follow ``OBS_LAYOUT``."""
    nxt = t + 1 if t < c.last_frame else c.last_frame
    root = c.ids[0]
    cos, sin = xmat[root, 0], xmat[root, 3]  # the root's x axis, projected on the floor
    norm = math.hypot(cos, sin)
    if norm == 0.0:
        norm = 1.0
    cos, sin = cos / norm, sin / norm

    obs[0] = pos[0, 2]
    k = 1
    for e in (0, 24):  # root_rot6d, object_rot6d: the first two columns, in the heading frame
        m = xmat[c.ids[e]]
        for col in range(2):
            obs[k + col] = m[col] * cos + m[3 + col] * sin
            obs[k + 2 + col] = -m[col] * sin + m[3 + col] * cos
            obs[k + 4 + col] = m[6 + col]
        k += 6
    for e in (0, 24):
        k = _heading(obs, k, cos, sin, vel[e, 0], vel[e, 1], vel[e, 2])
    for e in (0, 24):
        b = c.ids[e]
        k = _heading(obs, k, cos, sin, cvel[b, 0], cvel[b, 1], cvel[b, 2])
    for e in c.key_rows:
        k = _heading(obs, k, cos, sin, pos[e, 0] - pos[0, 0], pos[e, 1] - pos[0, 1], pos[e, 2] - pos[0, 2])
    f = sensordata[c.force_adr : c.force_adr + 72].reshape(24, 3)
    for hand in range(2):
        a, b = c.hand_bodies[hand, 0], c.hand_bodies[hand, 1]
        k = _heading(obs, k, cos, sin, f[a, 0] + f[b, 0], f[a, 1] + f[b, 1], f[a, 2] + f[b, 2])
    target = ref.state[nxt]
    for e in range(25):
        k = _heading(obs, k, cos, sin, target[e, 0] - pos[e, 0], target[e, 1] - pos[e, 1], target[e, 2] - pos[e, 2])
    n = c.hinge_qpos.shape[0]
    for i in range(n):
        h = qpos[c.hinge_qpos[i]]
        obs[k + i] = h
        obs[k + n + i] = qvel[c.hinge_dof[i]]
        obs[k + 2 * n + i] = ref.hinge[nxt, i] - h
    k += 3 * n
    for slot in range(2):  # target_*_rot6d: the first two columns of M^T R_ref
        m = xmat[c.ids[24 * slot]]
        for i in range(3):
            for col in range(2):
                obs[k] = (
                    m[i] * ref.mats[nxt, slot, 0, col] + m[3 + i] * ref.mats[nxt, slot, 1, col] + m[6 + i] * ref.mats[nxt, slot, 2, col]
                )
                k += 1
    obs[k] = t / c.last_frame


@_compiled
def post_step(
    obs, c, ref, t, action_norm, prev_pos, prev_vel, xpos, xquat, xmat, cvel, qpos, qvel, qacc, sensordata, qpos_log, force_log, n_log
):
    """Score frame ``t`` after ``mj_step``, log it, fill ``obs`` and advance ``prev_pos``/``prev_vel``.

    Returns ``(status, r_body, r_obj, r_reg, r_contact, label_match, mpjpe_m, object_pos_err_m,
    object_rot_err_rad)``; ``status`` is ``UNSTABLE`` (nothing else is computed or changed), or
    ``RUNNING`` or the termination code.
    """
    for i in range(qacc.shape[0]):
        if not abs(qacc[i]) < c.max_abs_qacc:
            return UNSTABLE, 0.0, 0.0, 0.0, 0.0, 0.0, math.nan, math.nan, math.nan

    pos = np.empty((25, 3))
    vel = np.empty((25, 3))
    err = np.zeros((4, 25))  # squared errors: position, rotation, velocity, angular velocity
    acc = 0.0
    for e in range(25):
        b = c.ids[e]
        dv2 = 0.0
        dot = 0.0
        for i in range(3):
            p = xpos[b, i]
            v = (p - prev_pos[e, i]) * c.fps
            pos[e, i], vel[e, i] = p, v
            dp = p - ref.state[t, e, i]
            err[0, e] += dp * dp
            dvel = v - ref.state[t, 25 + e, i]
            err[2, e] += dvel * dvel
            dw = cvel[b, i] - ref.state[t, 50 + e, i]
            err[3, e] += dw * dw
            dprev = v - prev_vel[e, i]
            dv2 += dprev * dprev
        for i in range(4):
            dot += xquat[b, i] * ref.quat[t, e, i]
        angle = 2.0 * math.acos(min(abs(dot), 1.0))
        err[1, e] = angle * angle
        if e < 24:
            acc += math.sqrt(dv2)

    body_exp = 0.0
    for row in range(4):
        body_exp += c.lambdas[0, row] * err[row, :24].sum()
    obj_exp = c.lambdas[1, 0] * err[0, 24] + c.lambdas[1, 1] * err[1, 24] + c.lambdas[1, 2] * err[2, 24] + c.lambdas[1, 3] * err[3, 24]
    r_reg = math.exp(c.action_weight * action_norm + c.acc_weight * acc)

    forces = sensordata[c.force_adr : c.force_adr + 72].reshape(24, 3)
    num_parts = c.part_separate.shape[0]
    mismatch = 0
    for p in range(num_parts):
        f0 = f1 = f2 = 0.0
        for b in range(24):
            w = c.part_matrix[p, b]
            if w != 0.0:
                f0 += w * forces[b, 0]
                f1 += w * forces[b, 1]
                f2 += w * forces[b, 2]
        free = math.sqrt(f0 * f0 + f1 * f1 + f2 * f2) < c.contact_threshold_n
        if free != (c.part_separate[p] > 0.5):
            mismatch += 1
    if num_parts == 0:
        r_contact, label_match = 1.0, 1.0
    else:
        r_contact, label_match = math.exp(c.contact_weight * mismatch), 1.0 - mismatch / num_parts

    qpos_log[n_log] = qpos
    force_log[n_log] = forces
    prev_pos[:] = pos
    prev_vel[:] = vel

    status = RUNNING
    for e in c.non_foot:
        if pos[e, 2] < c.termination_height_m and sensordata[c.floor_adr + e] > 0.0:
            status = FALL
            break
    if status == RUNNING:
        if err[0, :24].max() > c.termination_d2_m2:
            status = BODY_DEVIATION
        elif err[0, 24] > c.object_termination_d2_m2:
            status = OBJECT_DEVIATION

    observe(obs, c, ref, t, pos, vel, xmat, cvel, qpos, qvel, sensordata)
    mpjpe = np.sqrt(err[0, :24]).sum() / 24.0
    return status, math.exp(body_exp), math.exp(obj_exp), r_reg, r_contact, label_match, mpjpe, math.sqrt(err[0, 24]), math.sqrt(err[1, 24])
