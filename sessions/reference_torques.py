"""Regenerate the simulated patient's normal gait: its joint torques and joint angles per 2 %.

The simulated patient's voluntary torques (`sim.patient`) are fractions of "the torques of a
normal gait at the same phase". Those torques are taken here as the joint torques that realise
the project's reference gait on the project's own body (a 75 kg, 1.78 m Winter body in the
45 kg exoskeleton, passive patient, admittance 0): the torques the plant's joints actually
received in a walk of the slow gait that walks (T_step 1.0 s, td 0.12 s, A 0.28 m, step
0.25 m, h_z 0.05 m), averaged over its periodic strides. Each leg's stride runs from that leg's
touchdown (0 %) to its next touchdown (100 %), resampled every 2 %; the right leg is mirrored
into the left leg's signs (hip_z, hip_x and ankle_x change sign, see `controller.messages`) and
both legs are averaged. Torques are divided by the total mass (body + exoskeleton) [N·m/kg]
(``sim/data/reference_gait_joint_torques_2pct.csv``). The joint angles of the same strides
[rad], averaged the same way, are the patient's intended trajectory
(``sim/data/reference_gait_joint_angles_2pct.csv``).

Run ``python -m sessions.reference_torques OUT_DIR`` (about 50 s of CPU); it writes the walk to
OUT_DIR and both tables into ``sim/data``.
"""

from __future__ import annotations

import sys
from itertools import pairwise
from pathlib import Path

import numpy as np

from controller.gait import SLOW_REHABILITATION_GAIT
from controller.messages import LEG_JOINTS
from sessions.clinical_kinematics import touchdowns
from sessions.recording import Recording, load_recording
from sessions.trial import TrialConfig, run_trial
from sim.patient import MIRRORED_JOINTS, REFERENCE_ANGLE_CSV, REFERENCE_TORQUE_CSV

REFERENCE_GAIT = SLOW_REHABILITATION_GAIT.model_copy(update={"strides": 4})
PHASES = np.linspace(0.0, 100.0, 51)


def stride_samples(recording: Recording, legs: np.ndarray) -> np.ndarray:
    """(strides, 51, k) of a (ticks, 2, k) per-leg channel over each complete stride of a leg."""
    events = touchdowns(recording)
    strides = []
    for foot in (0, 1):
        ticks = [k for k, f in events if f == foot]
        for start, stop in pairwise(ticks[1:-1]):
            pct = np.linspace(0.0, 100.0, stop - start + 1)
            span = legs[start : stop + 1, foot]
            strides.append(
                np.stack([np.interp(PHASES, pct, span[:, j]) for j in range(span.shape[1])], 1)
            )
    return np.array(strides)


def left_signs(joints: np.ndarray) -> np.ndarray:
    """(ticks, 2, 6) per leg from (ticks, 12) joint values, the right leg in the left's signs."""
    sign = np.array([-1.0 if j in MIRRORED_JOINTS else 1.0 for j in LEG_JOINTS])
    return np.stack([joints[:, :6], joints[:, 6:] * sign], axis=1)


def write_tables(recording: Recording, total_mass_kg: float) -> None:
    """Both tables of ``sim/data`` from a recorded reference walk."""
    torques = stride_samples(recording, left_signs(recording["joint_torque_nm"] / total_mass_kg))
    loaded = recording["in_contact"].astype(float)[:, :, None]
    angles = stride_samples(
        recording, np.concatenate([left_signs(recording["q"][:, 7:]), loaded], 2)
    )
    torque_header = ",".join(f"{j}_nm_per_kg" for j in LEG_JOINTS)
    angle_header = ",".join(f"{j}_rad" for j in LEG_JOINTS) + ",foot_loaded_share"
    for path, strides, header in (
        (REFERENCE_TORQUE_CSV, torques, torque_header),
        (REFERENCE_ANGLE_CSV, angles, angle_header),
    ):
        rows = np.column_stack([PHASES, strides.mean(axis=0)])
        np.savetxt(
            path, rows, fmt="%.5f", delimiter=",", header="pct_gait_cycle," + header, comments=""
        )
        print(f"wrote {path} from {len(strides)} strides", file=sys.stderr)


def main(argv: list[str]) -> int:
    out = Path(argv[0] if argv else "reference-walk")
    config = TrialConfig(scenario="walk", gait=REFERENCE_GAIT, seed=1)
    result = run_trial(config, out)
    if result.fell:
        print(f"the reference walk fell: {result.metrics['fall_reason']}", file=sys.stderr)
        return 1
    write_tables(load_recording(result.recording_path), config.patient_mass_kg + config.exo_mass_kg)
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
