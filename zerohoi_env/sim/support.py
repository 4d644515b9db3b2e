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

import mujoco
import numpy as np

FOOT_BODIES = ("L_Ankle", "L_Toe", "R_Ankle", "R_Toe")
SUPPORT_DISTANCE_M = 0.02
"""A foot body supports the body in a reference frame when one of its geoms is within this
distance of the floor (references float or sink their feet by a centimetre or so)."""
SEAT_BODIES = ("Pelvis", "L_Hip", "R_Hip")
"""The bodies a seat carries (the pelvis and the thighs). With ``Support(sim, seat=True)``, in a
reference frame where one of them is within :data:`SUPPORT_DISTANCE_M` of the task's object and
the object stands on the floor (one of its geoms within that distance of it), the object takes a
share of the ground reaction there: a seated body's legs do not carry it."""
MOMENT_ARM_M = 0.05
"""Weight of a contact moment against a contact force: a moment of ``f * MOMENT_ARM_M`` costs as
much as a force ``f`` (about a third of a foot's half-length)."""


class Support:
    """Foot (and seat) contacts and the ground reaction of a :class:`~zerohoi_env.sim.model.SimModel`'s body."""

    def __init__(self, sim, seat: bool = False):
        m = sim.model
        self.sim = sim
        self.floor = m.geom("floor").id
        self.bodies = [m.body(name).id for name in FOOT_BODIES]
        self.geoms = [np.flatnonzero(m.geom_bodyid == b) for b in self.bodies]
        self.seat_bodies = [m.body(name).id for name in SEAT_BODIES] if seat and sim.has_object else []
        self.seat_geoms = [np.flatnonzero(m.geom_bodyid == b) for b in self.seat_bodies]
        # The object's collision hulls, not its visual mesh (which collides with nothing).
        hulls = (m.geom_bodyid == sim.object_body) & ((m.geom_contype | m.geom_conaffinity) != 0) if self.seat_bodies else []
        self.object_geoms = np.flatnonzero(hulls)
        self._fromto = np.zeros(6)
        self._jac = np.zeros((6, m.nv))
        self._weight = np.array([1.0, 1.0, 1.0] + [MOMENT_ARM_M**2] * 3)

    def contact_points(self, data: mujoco.MjData) -> list[tuple[int, np.ndarray]]:
        """(body id, point of the body's geom nearest the support, in metres) of each foot body within
        :data:`SUPPORT_DISTANCE_M` of the floor and (with ``seat``) each seat body within it of an
        object that stands on the floor, at ``data``'s positions (after ``mj_kinematics``)."""
        out = [
            (body, point) for body, geoms in zip(self.bodies, self.geoms) if (point := self._nearest(data, geoms, [self.floor])) is not None
        ]
        if self.seat_bodies and self._nearest(data, self.object_geoms, [self.floor]) is not None:
            out += [
                (body, point)
                for body, geoms in zip(self.seat_bodies, self.seat_geoms)
                if (point := self._nearest(data, geoms, self.object_geoms)) is not None
            ]
        return out

    def _nearest(self, data: mujoco.MjData, geoms, others) -> np.ndarray | None:
        """The point of ``geoms`` (geom ids) nearest to any of ``others``, None when none is within
        :data:`SUPPORT_DISTANCE_M`."""
        best, point = np.inf, None
        for g in geoms:
            for o in others:
                dist = mujoco.mj_geomDistance(self.sim.model, data, int(g), int(o), SUPPORT_DISTANCE_M, self._fromto)
                if dist < best:
                    best, point = dist, self._fromto[:3].copy()
        return point if best < SUPPORT_DISTANCE_M else None

    def ground_reaction(self, data: mujoco.MjData, root_wrench: np.ndarray) -> np.ndarray:
        """``J_c^T w`` (nv,): the generalized force of the feet's contact wrenches that give the root
        ``root_wrench`` (6,) (its rows of the generalized force to be supplied), zero when no foot
        touches the floor (nor, with ``seat``, the body a seat). ``data`` needs positions and
        ``xpos`` (as after ``mj_inverse``)."""
        m = self.sim.model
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
