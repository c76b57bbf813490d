"""The estimator, block 32 ([0063], claim 3): the body as the controller sees it from its sensors.

- Configuration: joint angles from the encoders, trunk attitude from the IMU, and the base
  position placed so that the kinematic chain reaches the supporting sole(s) where the foot
  position sensor sees them (double stance: average weighted by the measured loads). Base
  linear velocity from the zero velocity of the supporting sole(s).
- COG and ZMP: a Kalman filter per horizontal axis on the linear inverted pendulum
  c̈ = ω² (c - p), state [c, ċ, p, b] (p a random walk, b the nominal model's COG error, a slow
  random walk), measured by the kinematic COG of the nominal model (c + b), its velocity J_com·v,
  the centre of pressure of the load cells (p) and the body-COM sensor ([0019]: "body center of
  mass, from suitable sensors"; c, weighted as a 5 mm sensor). The patient's segments are not
  the model's (masses, centres of mass): the kinematic COG is off by b, 1-2 cm in the
  campaign's mismatch samples. The kinematics give the COG's motion tick by tick, the COM
  sensor where it is on average: b settles in 0.6 s (63 %), and starts at the first tick's
  difference. The filter is time-invariant, so its steady-state gain is computed once
  (discrete Riccati).
- Sole positions from the foot position sensor ([0019]) through a complementary filter with the
  kinematic sole velocity (`SolePositionFilter`): the sensor's millimetre of noise each tick,
  fed straight into the swing-foot and COG rows at their gains (25 and 8 /s) and differentiated
  by the inner loop's feed-forward, made the commanded torques jump by 20-60 N·m from one tick
  to the next (RMS of the second difference over the patent's gait, most joints); the motor
  lag filtered it out of the walk, but a 4 ms sensor delay made it fall.
- Trunk attitude from the IMU's attitude through a complementary filter with its gyro
  (`AttitudeFilter`), for the same reason: 1 mrad of attitude noise each tick at the attitude
  row's 15 /s is 15 mrad/s of noise on the hips' velocity references.
- COG height from the kinematics.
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
    cog_bias_m: np.ndarray  # (2,) x, y: the nominal model's kinematic COG minus the COG [m]
    zmp_m: np.ndarray  # (2,) filtered
    cop_measured_m: np.ndarray  # (2,) raw centre of pressure of both load cells
    vertical_load_n: np.ndarray  # (2,) [left, right]
    trunk_rpy_rad: np.ndarray  # (3,)
    sole_filtered_m: np.ndarray  # (2, 3) sole centres, `SolePositionFilter`


class LipmKalmanFilter:
    """Steady-state Kalman filter on the linear inverted pendulum with a COG bias, both axes.

    State per axis [c, ċ, p, b]; measurements [c + b, ċ, p, c] (kinematic COG, its rate, the
    centre of pressure, the COM sensor).
    """

    MEASUREMENT_STD = (0.002, 0.02, 0.01, 0.005)  # kinematic COG [m], rate [m/s], CoP [m], COM
    BIAS_WALK = 3e-4  # random walk of the bias [m/sqrt(s)]: 0.6 s to 63 % of a step of b

    def __init__(self, dt_s: float, com_height_m: float) -> None:
        w2 = GRAVITY_MPS2 / com_height_m
        self.A = np.array(
            [
                [1.0, dt_s, 0.0, 0.0],
                [w2 * dt_s, 1.0, -w2 * dt_s, 0.0],
                [0.0, 0.0, 1.0, 0.0],
                [0.0, 0.0, 0.0, 1.0],
            ]
        )
        self.H = np.array([[1.0, 0, 0, 1], [0, 1, 0, 0], [0, 0, 1, 0], [1, 0, 0, 0]])
        q_noise = np.diag([1e-8, (0.5 * dt_s) ** 2, 0.05**2 * dt_s, self.BIAS_WALK**2 * dt_s])
        r_noise = np.diag(np.square(self.MEASUREMENT_STD))
        P = solve_discrete_are(self.A.T, self.H.T, q_noise, r_noise)
        self.gain = P @ self.H.T @ np.linalg.inv(self.H @ P @ self.H.T + r_noise)
        self.x = np.zeros((4, 2))  # columns: x axis, y axis

    def reset(self, kinematic_cog_m: np.ndarray, sensed_cog_m: np.ndarray, zmp_m: np.ndarray):
        """Start at rest at the sensed COG, the bias the kinematic COG's offset from it [m]."""
        c, kin = sensed_cog_m[:2], kinematic_cog_m[:2]
        self.x = np.array([c, np.zeros(2), zmp_m, kin - c])

    def update(
        self,
        kinematic_cog_m: np.ndarray,
        cog_velocity_mps: np.ndarray,
        cop_m: np.ndarray,
        sensed_cog_m: np.ndarray,
    ) -> np.ndarray:
        """The state (4, 2) [m, m/s, m, m] after this tick's measurements."""
        predicted = self.A @ self.x
        measured = np.array([kinematic_cog_m[:2], cog_velocity_mps[:2], cop_m, sensed_cog_m[:2]])
        self.x = predicted + self.gain @ (measured - self.H @ predicted)
        return self.x


class SolePositionFilter:
    """Complementary filter of both sole centres [m]: the foot position sensor at low frequency,
    the kinematic sole velocity at high frequency, crossing over at 1/`TIME_CONSTANT_S`.

    The kinematics (encoders, gyro, the supports' zero velocity) know how a sole moves from one
    tick to the next to a few micrometres; the sensor knows where it is, to a millimetre each
    tick but without drift. The prediction uses the previous tick's velocity (an error of
    dt²·acceleration, micrometres). A white noise σ comes out as σ·sqrt(β/(2-β)), β = dt/(τ+dt):
    0.1 σ at τ = 50 ms, without the lag a low-pass filter of that bandwidth would add.
    """

    TIME_CONSTANT_S = 0.05

    def __init__(self, dt_s: float) -> None:
        self.dt_s = dt_s
        self.blend = dt_s / (self.TIME_CONSTANT_S + dt_s)
        self.position_m = np.zeros((2, 3))
        self.velocity_mps = np.zeros((2, 3))

    def reset(self, sensed_m: np.ndarray) -> None:
        """Start at the sensed positions (2, 3) [m], at rest."""
        self.position_m = np.array(sensed_m, dtype=float)
        self.velocity_mps = np.zeros((2, 3))

    def update(self, sensed_m: np.ndarray) -> np.ndarray:
        """The filtered sole centres (2, 3) [m] at this tick, from the sensed ones (2, 3) [m]."""
        predicted = self.position_m + self.dt_s * self.velocity_mps
        self.position_m = predicted + self.blend * (sensed_m - predicted)
        return self.position_m

    def moved(self, velocity_mps: np.ndarray) -> None:
        """The kinematic sole velocities (2, 3) [m/s] (world) of this tick, for the next."""
        self.velocity_mps = velocity_mps


class AttitudeFilter:
    """Complementary filter of the trunk's rotation: the IMU's attitude at low frequency, its
    gyro (trunk frame) at high frequency, crossing over at 1/`TIME_CONSTANT_S`.

    Integrated over τ, the gyro's 5 mrad/s of white noise is 0.04 mrad; the attitude's 1 mrad
    comes out as 0.07 mrad (σ·sqrt(β/(2-β)), β = dt/(τ+dt)).
    """

    TIME_CONSTANT_S = 0.1

    def __init__(self, dt_s: float) -> None:
        self.dt_s = dt_s
        self.blend = dt_s / (self.TIME_CONSTANT_S + dt_s)
        self.rotation = np.eye(3)

    def reset(self, rpy_rad: np.ndarray) -> None:
        """Start at the sensed attitude (roll, pitch, yaw) [rad]."""
        self.rotation = pin.rpy.rpyToMatrix(*np.asarray(rpy_rad, dtype=float))

    def update(self, rpy_rad: np.ndarray, rate_rad_s: np.ndarray) -> np.ndarray:
        """The filtered rotation (3, 3) from the sensed attitude [rad], trunk-frame rate [rad/s]."""
        predicted = self.rotation @ pin.exp3(self.dt_s * np.asarray(rate_rad_s, dtype=float))
        sensed = pin.rpy.rpyToMatrix(*np.asarray(rpy_rad, dtype=float))
        self.rotation = predicted @ pin.exp3(self.blend * pin.log3(predicted.T @ sensed))
        return self.rotation


class Estimator:
    """Turns `Measurements` into an `Estimate` using only the nominal model."""

    def __init__(self, nominal: NominalModel, dt_s: float, com_height_m: float) -> None:
        self.nominal = nominal
        self.kalman = LipmKalmanFilter(dt_s, com_height_m)
        self.kalman_started = False
        self.soles = SolePositionFilter(dt_s)
        self.attitude = AttitudeFilter(dt_s)
        self.base_velocity = np.zeros(3)
        self.weight_n = nominal.total_mass_kg * GRAVITY_MPS2

    def reset(self, meas: Measurements) -> Estimate:
        """Start from standing at rest on both feet."""
        self.base_velocity = np.zeros(3)
        self.kalman_started = False
        self.soles.reset(meas.foot_position_m)
        self.attitude.reset(meas.trunk_rpy_rad)
        return self.update(meas, supports=(0, 1))

    def update(
        self,
        meas: Measurements,
        supports: tuple[int, ...],
        toe_foot: int = -1,
        toe_x_m: float = 0.0,
    ) -> Estimate:
        """The estimate at one tick; ``toe_foot`` rolls on its toe line ``toe_x_m`` [m] ahead of
        its sole centre (its toe point, not its centre, is still)."""
        rotation = self.attitude.update(meas.trunk_rpy_rad, meas.trunk_rate_rad_s)
        joints = np.asarray(meas.joint_angle_rad, dtype=float)
        load = np.maximum(np.asarray(meas.foot_force_n)[:, 2], 0.0)
        q = self.nominal.configuration(np.zeros(3), rotation, joints)
        soles_m = self.nominal.sole_positions_m(q)
        weights = np.array([load[f] if f in supports else 0.0 for f in (0, 1)])
        if weights.sum() <= LOADED_FRACTION * self.weight_n:
            weights = np.array([1.0 if f in supports else 0.0 for f in (0, 1)])
        weights /= weights.sum()
        soles_world = self.soles.update(np.asarray(meas.foot_position_m, dtype=float))
        q[:3] = weights @ (soles_world - soles_m)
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
        self.soles.moved(kin.sole_jacobian[:, :3] @ v)
        cog_velocity = kin.com_jacobian @ v
        cop = self._centre_of_pressure(meas, kin, load)
        sensed_cog = np.asarray(meas.com_position_m, dtype=float)
        if not self.kalman_started:
            self.kalman.reset(kin.com_m, sensed_cog, cop)
            self.kalman_started = True
        x = self.kalman.update(kin.com_m, cog_velocity, cop, sensed_cog)
        return Estimate(
            q=q,
            v=v,
            kin=kin,
            cog_m=np.array([x[0, 0], x[0, 1], kin.com_m[2]]),
            cog_bias_m=x[3].copy(),
            cog_velocity_mps=np.array([x[1, 0], x[1, 1], cog_velocity[2]]),
            zmp_m=x[2].copy(),
            cop_measured_m=cop,
            vertical_load_n=load,
            trunk_rpy_rad=pin.rpy.matrixToRpy(rotation),
            sole_filtered_m=soles_world.copy(),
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
