"""The controller's own nominal model: kinematics, Jacobians and dynamics terms at one tick.

The controller is handed a `pin.Model` (its nominal body description) and keeps its own
`pin.Data`; it never sees the plant's model or state. One `update` per tick computes everything
the outer and inner loops need, in few Pinocchio calls (numpy call overhead dominates here).

Velocity coordinates are Pinocchio's free-flyer ones: v = [base linear (base frame), base
angular (base frame), 12 joint rates]. Cartesian Jacobians are expressed in the world-aligned
frame at the point of interest (``LOCAL_WORLD_ALIGNED``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from controller.messages import FOOT_NAMES, JOINT_NAMES, N_JOINTS

N_BASE = 6
KNEE_COLUMNS = (N_BASE + JOINT_NAMES.index("knee_l"), N_BASE + JOINT_NAMES.index("knee_r"))


@dataclass(frozen=True)
class KinematicState:
    """Nominal-model quantities at one configuration (world frame, SI)."""

    com_m: np.ndarray  # (3,)
    com_jacobian: np.ndarray  # (3, 18)
    sole_position_m: np.ndarray  # (2, 3) [left, right] sole centres
    sole_rotation: np.ndarray  # (2, 3, 3)
    sole_jacobian: np.ndarray  # (2, 6, 18) linear rows then angular rows
    sole_drift: np.ndarray  # (2, 6) J̇·v of each sole (spatial acceleration at a = 0)
    base_rotation: np.ndarray  # (3, 3)
    mass_matrix: np.ndarray  # (18, 18) including actuator armature
    nonlinear_effects: np.ndarray  # (18,) Coriolis, centrifugal and gravity terms
    velocity: np.ndarray  # (18,) the v the state was computed at


class NominalModel:
    """Wraps the controller's `pin.Model` and its private `pin.Data`."""

    def __init__(self, model: pin.Model) -> None:
        names = tuple(model.names[2:])
        if names != JOINT_NAMES or model.nv != N_BASE + N_JOINTS:
            raise ValueError(f"controller model must have the joints {JOINT_NAMES} in that order")
        self.model = model
        self.data = model.createData()
        self.sole_frames = tuple(model.getFrameId(f"{name}_sole") for name in FOOT_NAMES)
        self.total_mass_kg = float(sum(inertia.mass for inertia in model.inertias))
        self._upper = np.triu(np.ones((model.nv, model.nv), dtype=bool))  # where M is computed

    def configuration(self, base_position_m: np.ndarray, base_rotation: np.ndarray, joints):
        """Assemble q [nq] from a base pose and the 12 joint angles [rad]."""
        quat_xyzw = pin.Quaternion(base_rotation).coeffs()
        return np.concatenate([base_position_m, quat_xyzw, joints])

    def sole_placements(self, q: np.ndarray) -> list[pin.SE3]:
        """World placements of both soles at configuration q (forward kinematics only)."""
        pin.framesForwardKinematics(self.model, self.data, q)
        return [self.data.oMf[f].copy() for f in self.sole_frames]

    def sole_positions_m(self, q: np.ndarray) -> np.ndarray:
        """(2, 3) world positions [m] of both sole centres at configuration q (forward kinematics
        only)."""
        pin.framesForwardKinematics(self.model, self.data, q)
        placements = self.data.oMf
        return np.array([placements[f].translation for f in self.sole_frames])

    def update(self, q: np.ndarray, v: np.ndarray) -> KinematicState:
        model, data = self.model, self.data
        # One pass: placements, velocities, accelerations at a = 0 (the drift), joint Jacobians,
        # COM and its Jacobian, M (upper triangle) and the nonlinear effects.
        pin.computeAllTerms(model, data, q, v)
        pin.updateFramePlacements(model, data)
        lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        placements = data.oMf
        jac, drift, pos, rot = [], [], [], []
        for f in self.sole_frames:
            jac.append(pin.getFrameJacobian(model, data, f, lwa))
            drift.append(pin.getFrameAcceleration(model, data, f, lwa).vector)
            placement = placements[f]
            pos.append(placement.translation)
            rot.append(placement.rotation)
        upper = data.M  # only the upper triangle is computed: mirror it
        mass_matrix = np.where(self._upper, upper, upper.T)
        return KinematicState(
            com_m=data.com[0].copy(),
            com_jacobian=data.Jcom.copy(),
            sole_position_m=np.array(pos),
            sole_rotation=np.array(rot),
            sole_jacobian=np.array(jac),
            sole_drift=np.array(drift),
            base_rotation=data.oMi[1].rotation.copy(),
            mass_matrix=mass_matrix,
            nonlinear_effects=data.nle.copy(),
            velocity=np.array(v, dtype=float),
        )
