"""The estimator, block 32 ([0063], claim 3): the body as the controller sees it from its sensors.

- Configuration: joint angles from the encoders, trunk attitude from the IMU, and the base
  position placed so that the kinematic chain reaches the supporting sole(s) where the foot
  position sensor sees them (double stance: average weighted by the measured loads). Base
  linear velocity from the zero velocity of the supporting sole(s).
- COG and ZMP: a Kalman filter per horizontal axis on the linear inverted pendulum
  c̈ = ω² (c - p), state [c, ċ, p] (p a random walk), measured by the kinematic COG of the
  nominal model, its velocity J_com·v, and the centre of pressure of the load cells. The
  filter is time-invariant, so its steady-state gain is computed once (discrete Riccati).
- Swing sole position from the foot position sensor ([0019]); trunk attitude from the IMU; COG
  height from the kinematics.
- Standing calibration, sideways: at the first tick, standing on both feet, the split of the
  weight between the two load cells puts the centre of pressure under the true COG sideways;
  its difference from the kinematic COG of the nominal model (the patient's segments are not
  the model's: masses, centres of mass) is kept as an offset on the COG for the whole trial. A
  1.4 cm sideways offset of the patient's segment centres made the patent's gait fall in its
  first strides. Fore-aft the feet stand side by side, so the split says nothing there, and
  each foot's own centre of pressure at the first tick is that of the motors' initial ankle
  torques, not of the balance (6 mm behind the COG on the default plant): no offset in x.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from scipy.linalg import solve_discrete_are

from controller.jacobians import toe_jacobian
from controller.kinematics import KinematicState, NominalModel
from controller.messages import Measurements

GRAVITY_MPS2 = 9.81
LOADED_FRACTION = 0.02


@dataclass(frozen=True)
class Estimate:
    """Everything the outer loop feeds back, at one tick (world frame, SI)."""

    q: np.ndarray  # (19,)
    v: np.ndarray  # (18,)
    kin: KinematicState
    cog_m: np.ndarray  # (3,) filtered x, y; kinematic z
    cog_velocity_mps: np.ndarray  # (3,)
    zmp_m: np.ndarray  # (2,) filtered
    cop_measured_m: np.ndarray  # (2,) raw centre of pressure of both load cells
    vertical_load_n: np.ndarray  # (2,) [left, right]
    trunk_rpy_rad: np.ndarray  # (3,)
    sole_measured_m: np.ndarray  # (2, 3) sole centres from the foot position sensor


class LipmKalmanFilter:
    """Steady-state Kalman filter on the linear inverted pendulum, both horizontal axes."""

    def __init__(self, dt_s: float, com_height_m: float) -> None:
        w2 = GRAVITY_MPS2 / com_height_m
        self.A = np.array([[1.0, dt_s, 0.0], [w2 * dt_s, 1.0, -w2 * dt_s], [0.0, 0.0, 1.0]])
        q_noise = np.diag([1e-8, (0.5 * dt_s) ** 2, (0.05 * np.sqrt(dt_s)) ** 2])
        r_noise = np.diag([0.002**2, 0.02**2, 0.01**2])  # COG [m], COG rate [m/s], CoP [m]
        P = solve_discrete_are(self.A.T, np.eye(3), q_noise, r_noise)
        self.gain = P @ np.linalg.inv(P + r_noise)
        self.x = np.zeros((3, 2))  # columns: x axis, y axis

    def reset(self, cog_m: np.ndarray, zmp_m: np.ndarray) -> None:
        self.x = np.array([cog_m[:2], np.zeros(2), zmp_m])

    def update(self, cog_m: np.ndarray, cog_velocity_mps: np.ndarray, cop_m: np.ndarray):
        predicted = self.A @ self.x
        measured = np.array([cog_m[:2], cog_velocity_mps[:2], cop_m])
        self.x = predicted + self.gain @ (measured - predicted)
        return self.x


class Estimator:
    """Turns `Measurements` into an `Estimate` using only the nominal model."""

    def __init__(self, nominal: NominalModel, dt_s: float, com_height_m: float) -> None:
        self.nominal = nominal
        self.kalman = LipmKalmanFilter(dt_s, com_height_m)
        self.kalman_started = False
        self.base_velocity = np.zeros(3)
        self.weight_n = nominal.total_mass_kg * GRAVITY_MPS2
        self.cog_offset_m = np.zeros(3)  # standing calibration, sideways only [m]

    def reset(self, meas: Measurements) -> Estimate:
        """Start from standing at rest on both feet: calibrate the COG's sideways offset on the
        load cells' centre of pressure, then start the filter at the calibrated COG."""
        self.base_velocity = np.zeros(3)
        self.kalman_started = False
        self.cog_offset_m = np.zeros(3)
        est = self.update(meas, supports=(0, 1))
        if (est.vertical_load_n > LOADED_FRACTION * self.weight_n).all():
            self.cog_offset_m[1] = est.cop_measured_m[1] - est.kin.com_m[1]
            self.kalman_started = False
            est = self.update(meas, supports=(0, 1))
        return est

    def update(
        self,
        meas: Measurements,
        supports: tuple[int, ...],
        toe_foot: int = -1,
        toe_x_m: float = 0.0,
    ) -> Estimate:
        """The estimate at one tick; ``toe_foot`` rolls on its toe line ``toe_x_m`` [m] ahead of
        its sole centre (its toe point, not its centre, is still)."""
        rotation = pin.rpy.rpyToMatrix(*meas.trunk_rpy_rad)
        joints = np.asarray(meas.joint_angle_rad, dtype=float)
        load = np.maximum(np.asarray(meas.foot_force_n)[:, 2], 0.0)
        q = self.nominal.configuration(np.zeros(3), rotation, joints)
        soles_m = self.nominal.sole_positions_m(q)
        weights = np.array([load[f] if f in supports else 0.0 for f in (0, 1)])
        if weights.sum() <= LOADED_FRACTION * self.weight_n:
            weights = np.array([1.0 if f in supports else 0.0 for f in (0, 1)])
        weights /= weights.sum()
        sensed = np.asarray(meas.foot_position_m, dtype=float)
        q[:3] = weights @ (sensed - soles_m)
        omega = np.asarray(meas.trunk_rate_rad_s, dtype=float)
        v = np.concatenate([self.base_velocity, omega, meas.joint_velocity_rad_s])
        kin = self.nominal.update(q, v)
        # Base linear velocity from the zero velocity of the supporting soles (world-aligned);
        # the weight of a foot off the ground is zero; a foot rolling on its toe is still there.
        still = kin.sole_jacobian[:, :3, 3:]
        if toe_foot >= 0:
            still = still.copy()
            still[toe_foot] = toe_jacobian(kin, toe_foot, toe_x_m)[:, 3:]
        rhs = -(weights @ (still @ v[3:]))
        self.base_velocity = kin.base_rotation.T @ rhs
        v[:3] = self.base_velocity
        cog_velocity = kin.com_jacobian @ v
        cop = self._centre_of_pressure(meas, kin, load)
        cog = kin.com_m + self.cog_offset_m
        if not self.kalman_started:
            self.kalman.reset(cog, cop)
            self.kalman_started = True
        x = self.kalman.update(cog, cog_velocity, cop)
        return Estimate(
            q=q,
            v=v,
            kin=kin,
            cog_m=np.array([x[0, 0], x[0, 1], kin.com_m[2]]),
            cog_velocity_mps=np.array([x[1, 0], x[1, 1], cog_velocity[2]]),
            zmp_m=x[2].copy(),
            cop_measured_m=cop,
            vertical_load_n=load,
            trunk_rpy_rad=np.asarray(meas.trunk_rpy_rad, dtype=float),
            sole_measured_m=sensed,
        )

    def _centre_of_pressure(self, meas: Measurements, kin: KinematicState, load: np.ndarray):
        """Combined CoP of both load cells in the world (x, y) [m]; the COG when unloaded."""
        total = load.sum()
        if total <= LOADED_FRACTION * self.weight_n:
            return kin.com_m[:2].copy()
        local = np.zeros((2, 3, 1))  # each foot's CoP in its sole frame, a column
        local[:, :2, 0] = meas.foot_cop_m
        world = kin.sole_position_m + (kin.sole_rotation @ local)[:, :, 0]
        return load @ world[:, :2] / total
