"""Time what a simulated patient adds to each control tick: patient, surface EMG, EMG chain,
stiffening.

Per tick of a walk with a patient, the plant computes the patient's torques (`sim.patient`) and
samples 24 EMG channels (`sim.emg`); the loop runs the controller's EMG chain
(`controller.emg`) and the walking controller the stiffening's capture-point margin
(`controller.stiffening`) and the patient's intent, τ_EMG beyond the demanded torque
(`controller.admittance.PatientIntent`). Each is timed here alone on representative inputs (a
hemiparetic patient in mid stride, both soles on the ground); prints the median over repetitions
in µs of the thread's CPU time.

Usage: .venv/bin/python benchmarks/patient_tick.py [--repeat N]
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable

import numpy as np

from controller.admittance import PatientIntent
from controller.emg import EmgProcessor
from controller.messages import N_JOINTS
from controller.stiffening import Stiffening
from sessions.emg_calibration import calibrate_patient_emg
from sim.emg import EmgConfig, SurfaceEmg
from sim.patient import PROFILES, Patient

DT_S = 1e-3


def median_us(call: Callable[[], object], repeat: int) -> float:
    times = np.empty(repeat)
    for i in range(repeat):
        start = time.thread_time_ns()
        call()
        times[i] = time.thread_time_ns() - start
    return float(np.median(times) / 1e3)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=20000)
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    patient = Patient(PROFILES["hemiparetic-left"], 75.0, 2.0, DT_S, rng)
    still = np.zeros(N_JOINTS)
    for k in range(1500):  # a swing, then a touchdown at 0.5 s: the patient is mid stride
        patient.update(k * DT_S, still, still, np.array([k >= 500, True]))
    emg = SurfaceEmg(EmgConfig(), rng)
    chain = EmgProcessor(calibrate_patient_emg(emg, DT_S), DT_S)
    raw = emg.sample(patient.drive_nm)
    stiffening = Stiffening(0.104, 0.04)
    cog, cog_rate = np.array([0.02, 0.0, 0.9]), np.array([0.2, 0.05, 0.0])
    soles = np.array([[0.0, 0.14, 0.0], [0.25, -0.14, 0.0]])
    flat = np.stack([np.eye(3), np.eye(3)])
    loaded = np.ones(2, dtype=bool)
    intent = PatientIntent(DT_S, N_JOINTS)
    demand = 50.0 * rng.normal(size=N_JOINTS)
    tau_emg = chain.update(raw)

    def patient_intent() -> np.ndarray:
        intent.observe(demand)
        return intent.intent(tau_emg, walking=True)

    timings = {
        "patient torques (sim.patient)": lambda: patient.update(1.5, still, still, loaded),
        "surface EMG, 24 channels (sim.emg)": lambda: emg.sample(patient.drive_nm),
        "EMG chain -> tau_EMG (controller.emg)": lambda: chain.update(raw),
        "stiffening margin (controller.stiffening)": lambda: stiffening.factor(
            1.5, 0.001, cog, cog_rate, soles, flat
        ),
        "patient intent (controller.admittance)": patient_intent,
    }
    total = 0.0
    for name, call in timings.items():
        us = median_us(call, args.repeat)
        total += us
        print(f"{name:45s} {us:7.1f} µs")
    print(f"{'total per control tick':45s} {total:7.1f} µs")


if __name__ == "__main__":
    main()
