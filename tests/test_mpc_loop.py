"""The tactile MPC in closed loop against a contact plant, on a virtual clock."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from bt_gripper.control.contact_plant import ContactPlant, PlantParams
from bt_gripper.control.mpc_config import MpcConfig, StiffnessAdaptation
from bt_gripper.control.mpc_plan import failed_plan
from bt_gripper.control.tactile_mpc import MpcStep, TactileMpc

DT_S = 1.0 / 60.0
C_DESIRED = 5500.0


@dataclass
class Trace:
    time_s: np.ndarray
    area_px: np.ndarray
    steps: list[MpcStep]
    mpc: TactileMpc


def close_loop(config: MpcConfig, *, stiffness_factor: float, lag_s: float = 0.04,
               latency_s: float = 0.0, seed: int = 0, duration_s: float = 2.0,
               start_area_px: float = 1000.0, measure_width: bool = True) -> Trace:
    """Grasp from first contact: 25 Hz frames, WSG goals applied at 25 Hz, MPC at 60 Hz."""
    stiffness = config.k_c_px_per_mm * stiffness_factor
    params = PlantParams(stiffness_px_per_mm=stiffness, lag_s=lag_s,
                         frame_latency_s=latency_s, noise_px=50.0)
    plant = ContactPlant(params, width_mm=30.0 - start_area_px / stiffness, seed=seed)
    mpc = TactileMpc(config)
    mpc.reset(width_mm=plant.width_mm, contact_area_px=start_area_px)
    seen = -1
    times, areas, steps = [], [], []
    for _ in range(round(duration_s / DT_S)):
        frame = plant.latest_frame()
        area, age = None, 0.0
        if frame is not None and frame.frame_number != seen:
            seen = frame.frame_number
            area, age = frame.contact_area_px, plant.time_s - frame.timestamp_s
        step = mpc.step(contact_area_px=area, area_age_s=age,
                        width_mm=plant.width_mm if measure_width else None)
        plant.set_goal(step.goal.width_mm, step.goal.speed_mm_s)
        plant.step(DT_S)
        times.append(plant.time_s)
        areas.append(plant.true_area_px)
        steps.append(step)
    return Trace(np.array(times), np.array(areas), steps, mpc)


@pytest.fixture(scope="module")
def config() -> MpcConfig:
    return MpcConfig(c_desired_px=5500.0)  # Table II


def first_in_band_s(trace: Trace, band: float = 0.05) -> float:
    inside = np.abs(trace.area_px / C_DESIRED - 1.0) <= band
    assert inside.any(), "never reached c_desired"
    return float(trace.time_s[np.argmax(inside)])


def last_out_of_band_s(trace: Trace, band: float = 0.05) -> float:
    outside = np.abs(trace.area_px / C_DESIRED - 1.0) > band
    return float(trace.time_s[outside].max()) if outside.any() else 0.0


@pytest.mark.parametrize("seed", [0, 1])
@pytest.mark.parametrize("latency_s", [0.0, 0.04])
@pytest.mark.parametrize("stiffness_factor", [0.5, 1.0, 2.0])
def test_reaches_and_settles(config, stiffness_factor, latency_s, seed):
    trace = close_loop(config, stiffness_factor=stiffness_factor, latency_s=latency_s,
                       seed=seed)
    assert first_in_band_s(trace) < 0.5
    assert last_out_of_band_s(trace) < 0.6, "still leaves the 5 % band late in the grasp"
    assert trace.area_px.min() > 0.0
    assert trace.mpc.stats.fallbacks == 0


@pytest.mark.parametrize("stiffness_factor", [0.5, 1.0, 2.0])
def test_paper_model_without_adaptation_settles_on_an_ideal_gripper(config, stiffness_factor):
    """The fixed-K_c controller of the paper, WSG without lag: still within 0.5 s."""
    fixed = config.model_copy(update={"adaptation": StiffnessAdaptation(enabled=False)})
    trace = close_loop(fixed, stiffness_factor=stiffness_factor, lag_s=0.0)
    assert first_in_band_s(trace) < 0.5
    assert last_out_of_band_s(trace) < 1.0
    assert trace.area_px.min() > 0.0
    assert trace.mpc.stats.fallbacks == 0


@pytest.mark.parametrize(("stiffness_factor", "low", "high"), [(0.5, 0.4, 0.75), (1.0, 0.8, 1.25),
                                                               (2.0, 1.3, 2.5)])
def test_stiffness_ratio_is_learned(config, stiffness_factor, low, high):
    trace = close_loop(config, stiffness_factor=stiffness_factor)
    assert low <= trace.mpc.stiffness_ratio <= high


@pytest.mark.parametrize("stiffness_factor", [0.5, 1.0, 2.0])
def test_every_command_respects_the_box(config, stiffness_factor):
    limits = config.limits
    trace = close_loop(config, stiffness_factor=stiffness_factor, seed=3)
    for step in trace.steps:
        assert limits.width_min_mm <= step.goal.width_mm <= limits.width_max_mm
        assert config.goal_speed_floor_mm_s <= step.goal.speed_mm_s <= limits.speed_max_mm_s
        assert abs(step.accel_mm_s2) <= limits.accel_max_mm_s2
    assert abs(trace.mpc.state[2]) <= limits.speed_max_mm_s


def test_area_is_predicted_between_frames(config):
    mpc = TactileMpc(config)
    mpc.reset(width_mm=30.0, contact_area_px=2000.0)
    first = mpc.step(contact_area_px=2000.0)
    assert first.measured and first.contact_area_px == 2000.0
    _, _, v = mpc.state
    assert v < 0.0   # closing, so the model predicts a growing area
    second = mpc.step()
    assert not second.measured
    assert second.contact_area_px == pytest.approx(
        2000.0 - config.k_c_px_per_mm * config.dt_s * 0.0)  # v_0 was 0 at the first tick
    third = mpc.step()
    assert third.contact_area_px > second.contact_area_px


def test_measured_width_replaces_the_model(config):
    mpc = TactileMpc(config)
    mpc.reset(width_mm=30.0, contact_area_px=5500.0)
    mpc.step(contact_area_px=5500.0, width_mm=29.5)
    assert mpc.state[1] != pytest.approx(30.0, abs=1e-3)
    step = mpc.step(width_mm=29.0)
    assert abs(step.goal.width_mm - 29.0) < 0.05


def test_old_frames_are_carried_forward_with_the_width_change(config):
    mpc = TactileMpc(config.model_copy(update={"adaptation": StiffnessAdaptation(enabled=False)}))
    mpc.reset(width_mm=30.0, contact_area_px=5500.0)
    for width in (30.0, 29.99):
        mpc.step(width_mm=width)
    # A frame captured two ticks ago, when the width was 0.02 mm wider than now.
    step = mpc.step(contact_area_px=5000.0, area_age_s=2 * config.dt_s, width_mm=29.98)
    assert step.contact_area_px == pytest.approx(5000.0 + config.k_c_px_per_mm * 0.02, rel=1e-6)


@pytest.mark.parametrize(("width_mm", "speed_mm_s"), [(70.0, 0.0), (67.95, 9.0), (0.02, -9.0)])
def test_infeasible_start_falls_back_safely(config, width_mm, speed_mm_s):
    limits = config.limits
    mpc = TactileMpc(config)
    mpc.reset(width_mm=width_mm, contact_area_px=5500.0, speed_mm_s=speed_mm_s)
    step = mpc.step(contact_area_px=5500.0)
    assert step.path == "fallback_brake"
    assert mpc.stats.fallbacks == 1 and "infeasible" in mpc.stats.last_failure
    assert limits.width_min_mm <= step.goal.width_mm <= limits.width_max_mm
    assert step.goal.speed_mm_s <= limits.speed_max_mm_s
    assert abs(step.accel_mm_s2) <= limits.accel_max_mm_s2
    assert abs(mpc.state[2]) < abs(speed_mm_s) or speed_mm_s == 0.0   # it brakes


def test_failed_solve_shifts_the_previous_plan(config, monkeypatch):
    mpc = TactileMpc(config)
    mpc.reset(width_mm=30.0, contact_area_px=3000.0)
    planned = mpc.step(contact_area_px=3000.0)
    assert planned.path == "osqp"
    previous = mpc._plan.copy()
    monkeypatch.setattr(mpc.solver, "solve",
                        lambda *a, **k: failed_plan(config.horizon, "maximum iterations", 1000))
    shifted = mpc.step()
    assert shifted.path == "fallback_shift"
    assert shifted.accel_mm_s2 == pytest.approx(previous[1])
    again = mpc.step()
    assert again.accel_mm_s2 == pytest.approx(previous[2])
    assert mpc.stats.fallbacks == 2


def test_no_previous_plan_means_brake(config, monkeypatch):
    mpc = TactileMpc(config)
    mpc.reset(width_mm=30.0, contact_area_px=3000.0, speed_mm_s=-2.0)
    monkeypatch.setattr(mpc.solver, "solve",
                        lambda *a, **k: failed_plan(config.horizon, "maximum iterations", 1000))
    step = mpc.step()
    assert step.path == "fallback_brake" and step.accel_mm_s2 > 0.0
    assert mpc.stats.fallbacks == 1


def test_setpoint_can_change(config):
    mpc = TactileMpc(config)
    mpc.reset(width_mm=30.0, contact_area_px=5500.0)
    mpc.c_desired_px = 3000.0
    assert mpc.step(contact_area_px=5500.0).accel_mm_s2 > 0.0   # open to lose contact area
    with pytest.raises(ValueError, match="c_desired_px"):
        mpc.c_desired_px = -1.0


def test_bad_measurements_are_refused(config):
    mpc = TactileMpc(config)
    with pytest.raises(RuntimeError):
        mpc.step()
    mpc.reset(width_mm=30.0)
    with pytest.raises(ValueError, match="contact_area_px"):
        mpc.step(contact_area_px=float("nan"))
    with pytest.raises(ValueError, match="width_mm"):
        mpc.step(width_mm=float("inf"))


def test_plant_applies_goals_and_frames_at_their_rates():
    """The test plant itself: 25 Hz goal latching, rate-limited motion, delayed 25 Hz frames."""
    params = PlantParams(stiffness_px_per_mm=50000.0, lag_s=0.0, frame_latency_s=0.04,
                         noise_px=0.0)
    plant = ContactPlant(params, width_mm=30.0)
    plant.step(0.001)                     # the latch at t = 0 has passed with the old goal
    plant.set_goal(29.9, 1.0)
    plant.step(0.038)
    assert plant.width_mm == pytest.approx(30.0)          # not latched before t = 0.04 s
    plant.step(0.001 + 0.05)
    assert plant.width_mm == pytest.approx(30.0 - 0.05, abs=1e-6)   # 1 mm/s for 50 ms
    plant.step(0.1)
    assert plant.width_mm == pytest.approx(29.9)
    assert plant.true_area_px == pytest.approx(5000.0)
    frame = plant.latest_frame()
    assert frame is not None and frame.timestamp_s <= plant.time_s - 0.04 + 1e-9
    assert frame.frame_number == round(frame.timestamp_s * 25.0)
