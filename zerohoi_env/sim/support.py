"""The ground's share of the inverse dynamics: which feet carry the body, and with what wrench.

Contact-free inverse dynamics (``mj_inverse``) of a floating body returns, in the root's six rows,
the wrench that would have to act on the pelvis to move it along the reference; a standing body
gets that wrench from the floor, through its feet. This module finds the feet that touch the floor
in a reference pose and distributes the root wrench over them, so that the leg hinges can be given
the torques that carry the body (and what it holds) instead of the torques that swing a hanging leg:

    tau = qfrc_inverse - J_c^T w,   with w such that (J_c^T w)_root = qfrc_root,

where ``J_c`` stacks the feet's 6-row point Jacobians at their floor contact points and ``w`` is the
minimum weighted norm solution (moments weighted as forces at :data:`MOMENT_ARM_M`, which keeps
the centre of pressure near each contact point). The floor's unilaterality and friction are not
imposed: a reference whose root wrench no foot placement can give yields torques that do not
balance it, as no feedforward could. This is the static part of the whole-body controllers'
floating-base inverse dynamics (e.g. Righetti et al., "Optimal distribution of contact forces with
inverse-dynamics control", IJRR 2013), solved in closed form.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

FOOT_BODIES = ("L_Ankle", "L_Toe", "R_Ankle", "R_Toe")
SUPPORT_DISTANCE_M = 0.02
"""A foot body supports the body in a reference frame when one of its geoms is within this
distance of the floor (references float or sink their feet by a centimetre or so)."""
MOMENT_ARM_M = 0.05
"""Weight of a contact moment against a contact force: a moment of ``f * MOMENT_ARM_M`` costs as
much as a force ``f`` (about a third of a foot's half-length)."""


class Support:
    """Foot contacts and the ground reaction of a :class:`~zerohoi_env.sim.model.SimModel`'s body."""

    def __init__(self, sim, model: mujoco.MjModel | None = None):
        """``model``: a model compiled from ``sim``'s with the same bodies and geoms (e.g. with
        sensors added) whose ``MjData`` will be passed; default ``sim.model``."""
        m = self.model = model if model is not None else sim.model
        self.sim = sim
        self.floor = m.geom("floor").id
        self.bodies = [m.body(name).id for name in FOOT_BODIES]
        self.geoms = [np.flatnonzero(m.geom_bodyid == b) for b in self.bodies]
        self._fromto = np.zeros(6)
        self._jac = np.zeros((6, m.nv))
        self._weight = np.array([1.0, 1.0, 1.0] + [MOMENT_ARM_M**2] * 3)

    def contact_points(self, data: mujoco.MjData) -> list[tuple[int, np.ndarray]]:
        """(body id, point on the floor in metres) of each foot body within
        :data:`SUPPORT_DISTANCE_M` of the floor, at ``data``'s positions (after ``mj_kinematics``)."""
        m = self.model
        out = []
        for body, geoms in zip(self.bodies, self.geoms):
            best, point = np.inf, None
            for g in geoms:
                dist = mujoco.mj_geomDistance(m, data, int(g), self.floor, SUPPORT_DISTANCE_M, self._fromto)
                if dist < best:
                    best, point = dist, self._fromto[:3].copy()
            if best < SUPPORT_DISTANCE_M:
                out.append((body, point))
        return out

    def ground_reaction(self, data: mujoco.MjData, root_wrench: np.ndarray) -> np.ndarray:
        """``J_c^T w`` (nv,): the generalized force of the feet's contact wrenches that give the root
        ``root_wrench`` (6,) (its rows of the generalized force to be supplied), zero when no foot
        touches the floor. ``data`` needs positions and ``xpos`` (as after ``mj_inverse``)."""
        m = self.model
        points = self.contact_points(data)
        if not points:
            return np.zeros(m.nv)
        jac = np.zeros((6 * len(points), m.nv))
        for k, (body, point) in enumerate(points):
            mujoco.mj_jac(m, data, self._jac[:3], self._jac[3:], point, body)
            jac[6 * k : 6 * k + 6] = self._jac
        a = jac[:, self.sim.root_dof].T  # (6, 6k): the root rows of J_c^T
        w_inv = np.tile(self._weight, len(points))
        wrench = w_inv * (a.T @ np.linalg.solve((a * w_inv) @ a.T, root_wrench))
        return jac.T @ wrench

    def stance_torques(self, data: mujoco.MjData, pelvis_wrench_world: np.ndarray) -> np.ndarray:
        """(nb,) hinge torques (N m) with which the legs standing on the floor at ``data``'s state
        push the pelvis with ``pelvis_wrench_world`` (6,: force, torque; world frame), quasi-statically
        (Pratt's virtual model control through the stance feet); zero in flight.

        The free joint's rotational rows are in the pelvis frame, so the torque is turned into it."""
        root = data.xquat[self.sim.body_ids[0]]
        r = np.empty(9)
        mujoco.mju_quat2Mat(r, root)
        wrench = np.concatenate([pelvis_wrench_world[:3], r.reshape(3, 3).T @ pelvis_wrench_world[3:]])
        return -self.ground_reaction(data, wrench)[self.sim.hinge_dof]


@dataclass(frozen=True)
class BalanceGains:
    """Gains of the virtual spring-damper that pulls the pelvis back to its reference pose.

    A 75 kg body on its feet: 1500 N/m is a 0.7 Hz horizontal sway, critically damped; 300 N m/rad
    against the trunk's roughly 10 kg m^2 about the feet, about 0.9 Hz."""

    position_n_per_m: float = 1500.0
    velocity_n_s_per_m: float = 670.0
    rotation_nm_per_rad: float = 300.0
    angular_velocity_nm_s_per_rad: float = 110.0


def pelvis_wrench(
    pos_err_m: np.ndarray, vel_err_m_s: np.ndarray, rot_err_rad: np.ndarray, angvel_err_rad_s: np.ndarray, gains: BalanceGains
) -> np.ndarray:
    """(6,) world force (N) and torque (N m) of the pelvis's virtual spring-damper, from its errors
    (reference minus simulated: position, velocity, rotation vector, angular velocity; world frame)."""
    force = gains.position_n_per_m * pos_err_m + gains.velocity_n_s_per_m * vel_err_m_s
    torque = gains.rotation_nm_per_rad * rot_err_rad + gains.angular_velocity_nm_s_per_rad * angvel_err_rad_s
    return np.concatenate([force, torque])
