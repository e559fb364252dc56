"""The `Physics` of the double pendulum: dm_control's physics with the paper's quantities read by name, the
disturbance applied at every physics step, and the rig's actuator (`pdip_mj.rig`) between the commands and
MuJoCo's ``ctrl``.  Conventions: `pdip_mj.params`."""

from __future__ import annotations

import mujoco
import numpy as np
from dm_control import mujoco as dm_mujoco
from dm_control.mujoco import wrapper

from pdip_mj.disturbance import Disturbance
from pdip_mj.model import build_model
from pdip_mj.params import CART_OUTPUTS, OUTPUTS, POLE_OUTPUTS, Params, as_params
from pdip_mj.rig import Actuator

__all__ = ["JOINTS", "Physics"]

#: Joint names in ``qpos`` order: the generalised coordinates q of the paper.
JOINTS = OUTPUTS


class Physics(dm_mujoco.Physics):
    """Physics of the double pendulum with the quantities of the paper read by name.

    The joints' ``qpos``/``qvel``/dof indices are looked up by name once (dm_control's named indexing costs
    ~3 µs a read, which the closed loop would pay several times a step).  ``disturbance`` (a `Disturbance`
    or None) is applied through ``qfrc_applied`` at every physics step (`advance`).  ``actuator`` (a
    `pdip_mj.rig.Actuator`: delay, lag, force noise) takes the commands (`command`) and writes ``ctrl`` at each
    physics step; None (the ideal actuator): a command is ``ctrl`` as given.
    """

    disturbance: Disturbance | None = None
    actuator: Actuator | None = None

    def step(self, nstep: int = 1) -> None:
        """dm_control's step (state checked, derived quantities up to date), with the disturbance applied."""
        with self.check_invalid_state():
            self.advance(nstep)
            if self.legacy_step:
                mujoco.mj_step1(self.model.ptr, self.data.ptr)

    def advance(self, nstep: int) -> None:
        """``nstep`` physics steps with the disturbance applied (no checks, derived fields stale): one MuJoCo
        call per stretch of constant force of `Disturbance.stretches`, each stepped by the actuator if there
        is one (`pdip_mj.rig.Actuator.run`)."""
        model, data, profile, actuator = self.model.ptr, self.data.ptr, self.disturbance, self.actuator
        step = mujoco.mj_step if actuator is None else actuator.run
        if profile is None:
            step(model, data, nstep)
            return
        forces, dofs = self.data.qfrc_applied, self.indices()[1]
        for count, force in profile.stretches(data.time, model.opt.timestep, nstep):
            forces[dofs] = force
            step(model, data, count)

    def command(self, action: np.ndarray) -> None:
        """The controller's command u(k), N: to the rig's actuator if there is one, else straight to ``ctrl``."""
        if self.actuator is not None:
            self.actuator.command(action)
        else:
            self.set_control(action)

    @classmethod
    def from_params(cls, params: Params | None = None) -> Physics:
        """A new `Physics` of the MJCF compiled for ``params`` (default Table I)."""
        return cls.from_model(wrapper.MjModel(build_model(as_params(params))))

    def indices(self) -> tuple[np.ndarray, np.ndarray]:
        """``qpos`` addresses and dof (``qvel``) indices of `JOINTS`, looked up by name once."""
        if getattr(self, "_joint_indices", None) is None:
            ids = [self.model.name2id(j, "joint") for j in JOINTS]
            self._joint_indices = (self.model.jnt_qposadr[ids].copy(), self.model.jnt_dofadr[ids].copy())
        return self._joint_indices

    def cart_positions(self) -> np.ndarray:
        """[x1, x2], m."""
        return self.data.qpos[self.indices()[0][list(CART_OUTPUTS)]]

    def pole_angles(self) -> np.ndarray:
        """[θ1, θ2], rad; positive tips the pendulum towards −x."""
        return self.data.qpos[self.indices()[0][list(POLE_OUTPUTS)]]

    def generalized_position(self) -> np.ndarray:
        """q = [x1, θ1, x2, θ2]."""
        return self.data.qpos[self.indices()[0]]

    def generalized_velocity(self) -> np.ndarray:
        """q̇ = [ẋ1, θ̇1, ẋ2, θ̇2]."""
        return self.data.qvel[self.indices()[1]]

    def state(self) -> np.ndarray:
        """x = [q, q̇], the paper's 8-state vector."""
        qpos, qvel = self.indices()
        return np.concatenate([self.data.qpos[qpos], self.data.qvel[qvel]])

    def set_state_vector(self, x: np.ndarray) -> None:
        """Set q and q̇ from the 8-vector x = [q, q̇] and recompute derived quantities."""
        qpos, qvel = self.indices()
        self.data.qpos[qpos] = x[:len(JOINTS)]
        self.data.qvel[qvel] = x[len(JOINTS):]
        self.forward()

    def spring_length(self) -> float:
        """l_d, the 3-D distance between sites A and B, m."""
        return float(self.named.data.ten_length["spring"])

    def spring_tension(self) -> float:
        """k_s (l_d − l_o), N: positive when the spring is stretched and pulls A and B together."""
        k = self.named.model.tendon_stiffness["spring"]
        lo = self.named.model.tendon_lengthspring["spring"][0]
        return float(k * (self.spring_length() - lo))
