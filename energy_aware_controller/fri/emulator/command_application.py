"""The newest command applied to the plant per client command mode (step 4 of the emulator's cycle):
held, position-set, or the torque law."""
from __future__ import annotations

import numpy as np
import pinocchio as pin

from ..wire import NUMBER_OF_JOINTS


WRENCH_VALUES = 6


class CommandApplication:
    """The plant step of :class:`.robot.FriRobotEmulator` (TORQUE, WRENCH, POSITION / JOINT_POSITION)."""

    def _step_plant(self) -> None:
        """Step 4: hold the arm, set it to the commanded position, or step the torque law
        (the external torque ``τ_ext`` is in ``self.sim`` already, set_external_torque)."""
        sim = self.sim
        active = self._state == self._states["COMMANDING_ACTIVE"]
        external = self._external_torque
        if not active:  # held by the brakes: q̇ = 0, the plant is not stepped
            sim.engage_brake()
            self._tau_drive = self._gravity_nm(sim.q_rad) - external
            self._sim_time_s += self._period_s
            return
        sim.release_brake()
        if self._position_mode:  # the robot's position controller, taken as ideal
            # q_cmd passed the command checks (7 finite values): the unchecked set
            q_before = sim.q_rad
            sim.set_state_finite(self._q_cmd, (self._q_cmd - q_before) / self._period_s)
            self._tau_drive = self._gravity_nm(self._q_cmd) - external  # q = q_cmd now
            self._sim_time_s += self._period_s
            return
        stale = self._cycle_index - self._tau_cmd_cycle > self.config.reply_deadline_cycles
        if stale and (self._tau_cmd.any() or self._wrench_cmd.any()):
            # never apply a torque or wrench older than the reply deadline
            self._tau_cmd = np.zeros(NUMBER_OF_JOINTS)
            self._wrench_cmd = np.zeros(WRENCH_VALUES)
            self.status.counters.stale_torque_dropped += 1
        tau_fri = self._tau_cmd if self._torque_mode else np.zeros(NUMBER_OF_JOINTS)
        wrench = self._wrench_cmd if self._wrench_mode and self._wrench_cmd.any() else None
        for _ in range(self._steps_per_cycle):
            q, qd = sim.q_rad, sim.qd_rad_per_s
            tau = self._gravity_nm(q) + self._K * (self._q_cmd - q) - self._D * qd + tau_fri
            if wrench is not None:
                tau = tau + self._flange_jacobian(q).T @ wrench
            # tau is finite float64 (finite state and commands): the unchecked step; the
            # Simulation clamps it to the drive limits (the URDF efforts)
            if sim.step_finite(tau).any_clamped:
                self.status.counters.torque_clipped += 1
        self._tau_drive = sim.applied_torque_nm
        self._sim_time_s += self._period_s

    def _flange_jacobian(self, q: np.ndarray) -> np.ndarray:
        """The flange's 6×7 Jacobian [v; ω] in the flange frame (the wrench's axes)."""
        model = self.robot.model
        return pin.computeFrameJacobian(model, self._pin_data, np.asarray(q, dtype=float), self._flange_frame,
                                        pin.ReferenceFrame.LOCAL)
