"""A controller that raises ends the trial with one clear error carrying the tick's time (or 0
when it raises while planning, before the first tick)."""

from __future__ import annotations

from pathlib import Path

import pytest

from controller.messages import Command, Measurements
from controller.posture import PostureController
from sessions import trial
from sessions.trial import ScenarioRun, TrialConfig, TrialError, run_trial
from sim.body import BodyModel

DEFECT_AT_S = 0.25


class _DefectAt:
    """The real posture controller with a defect that raises from ``DEFECT_AT_S`` on (the
    product's controllers cannot be made to fail on demand)."""

    def __init__(self, inner: PostureController) -> None:
        self.inner = inner

    def step(self, meas: Measurements) -> Command:
        if meas.t_s >= DEFECT_AT_S:
            raise ZeroDivisionError("float division by zero")
        return self.inner.step(meas)


def _failure(defective: type[_DefectAt], tmp_path: Path, monkeypatch) -> TrialError:
    """The error of a stand trial whose posture controller is wrapped in ``defective``."""

    def stand(config: TrialConfig, body: BodyModel, dt_s: float) -> ScenarioRun:
        q0 = body.neutral_standing()
        return ScenarioRun(defective(PostureController(body.model, q0)), 1.0, q0)

    monkeypatch.setitem(trial.SCENARIOS, "stand", stand)
    with pytest.raises(TrialError) as failure:
        run_trial(TrialConfig(scenario="stand"), tmp_path)
    return failure.value


def test_a_raising_controller_ends_the_trial_with_its_time_and_reason(
    tmp_path: Path, monkeypatch
) -> None:
    failure = _failure(_DefectAt, tmp_path, monkeypatch)
    assert failure.t_s == pytest.approx(DEFECT_AT_S, abs=1.5e-3)
    assert str(failure) == "the controller failed (ZeroDivisionError: float division by zero)"


class _DefectInPrepare(_DefectAt):
    """A defect in the planning the loop asks for before the first tick."""

    def prepare(self, meas: Measurements) -> None:
        raise ValueError("no plan from this posture")


def test_a_controller_that_raises_while_planning_ends_the_trial_at_0_s(
    tmp_path: Path, monkeypatch
) -> None:
    failure = _failure(_DefectInPrepare, tmp_path, monkeypatch)
    assert failure.t_s == 0.0
    assert str(failure) == "the controller failed (ValueError: no plan from this posture)"
