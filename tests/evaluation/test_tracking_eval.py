"""``daiss-tracking-eval``: every bound below is derived from the models it measures.

The numbers the derivations use (module docstrings of `tracking_eval`, `teleop_rig`,
`simulated_tracker`, and the MJCF servos):

* tracker jitter: position 0.25 mm 3-D RMS, so per axis σ = 0.25/√3 = 0.144 mm;
  orientation 0.05° RMS (0.0289° per axis); independent draws per frame;
* one 60 Hz tracker frame per control tick (dt = 16.7 ms); the 15 ms tracker latency is
  under one tick, so frame k (measured at tick k) drives the command of tick k+1;
* the mapping is a rotation with scale 1 (norm-preserving); the target queue reaches a
  new command in its tick (tick-to-tick steps ≪ the 0.25 m/s · dt = 4.2 mm cap);
* the steady window is the last STEADY_S = 1 s of the dwell: N = 60 frames per sample,
  4 samples (2 trials × 2 arms) in the runs with seed 3;
* for a 3-D Gaussian with per-axis σ, E|n| = σ·E|χ₃| with E|χ₃| = 2√(2/π) = 1.596.
"""

import dataclasses
import json
import math

import numpy as np
import pytest

from lerobot_daiss.evaluation import teleop_rig, tracking_eval
from lerobot_daiss.evaluation.tracking_eval import crossing_time
from lerobot_daiss.features import ARMS
from lerobot_daiss.geometry import Pose
from lerobot_daiss.sim.scene import DaissScene
from lerobot_daiss.teleoperators.simulated_tracker import SimulatedTrackerConfig

KEYS = {
    "position_error_mm_mean",
    "position_error_mm_std",
    "orientation_error_deg_mean",
    "orientation_error_deg_std",
    "latency_s_mean",
    "latency_s_std",
    "command_jitter_mm",
    "per_arm",
    "n_trials",
    "samples",
    "blocked_commands",
    "collisions",
}

TICK_S = 1 / 60
N_STEADY = 60
N_SAMPLES = 4
MEAN_CHI3 = 2 * math.sqrt(2 / math.pi)
POSITION_SIGMA_MM = 0.25 / math.sqrt(3)
ORIENTATION_SIGMA_DEG = 0.05 / math.sqrt(3)
SEED_3 = ["--n-trials", "2", "--seed", "3"]


def noiseless(latency_s: float = 0.015, filter_hz: float = 0.0) -> dict:
    """The seed-3 run with a tracker that has neither position nor orientation jitter."""
    tracker = SimulatedTrackerConfig(
        rate_hz=60.0, position_noise_m=0.0, orientation_noise_rad=0.0, latency_s=latency_s, seed=3
    )
    results, rig = tracking_eval.run_trials(2, 3, tracker, filter_hz)
    return tracking_eval.summarize(results, rig, filter_hz)


def slowest_servo_lag_s() -> float:
    """Largest ramp-following lag (kv + b)/kp (s) of the scene's joint position servos: a PD
    servo tracking a ramp of speed v settles at kp·e = (kv + b)·v (gravity compensated)."""
    model = DaissScene().model
    kp = model.actuator_gainprm[:, 0]
    kv = -model.actuator_biasprm[:, 2]
    damping = model.dof_damping[model.jnt_dofadr[model.actuator_trnid[:, 0]]]
    return float(np.max((kv + damping) / kp))


@pytest.fixture(scope="module")
def default_run():
    return tracking_eval.evaluate(SEED_3)


@pytest.fixture(scope="module")
def quiet_run():
    """The same run with no position jitter (the orientation jitter remains, same draws)."""
    return tracking_eval.evaluate([*SEED_3, "--position-noise-mm", "0"])


@pytest.fixture(scope="module")
def noiseless_run():
    return noiseless()


def test_main_prints_one_json_line(capsys):
    tracking_eval.main(["--n-trials", "1"])
    lines = capsys.readouterr().out.strip().splitlines()
    assert len(lines) == 1
    summary = json.loads(lines[0])
    assert KEYS <= set(summary)
    assert set(summary["per_arm"]) == {"probe", "needle"}
    assert summary["n_trials"] == 1 and summary["samples"] == 2


def test_default_errors_are_what_the_tracker_jitter_explains(default_run, quiet_run):
    s = default_run
    assert s["samples"] == N_SAMPLES and s["collisions"] == 0 and s["blocked_commands"] == 0
    assert s["clamped_commands"] == 0

    # Command jitter = the tracker's position noise, passed unfiltered through a
    # norm-preserving mapping. Per sample, Σ|c − c̄|²/σ² over the window is χ² with
    # 3(N − 1) = 177 dof, so the RMS is 0.25 mm · √(177/180) = 0.248 mm with relative sd
    # 1/√(2·177) = 0.053, i.e. 0.027 for the mean of 4 samples: ±4 sd is ±0.106.
    expected_jitter = 0.25 * math.sqrt((N_STEADY - 1) / N_STEADY)
    relative_sd = 1 / math.sqrt(2 * 3 * (N_STEADY - 1) * N_SAMPLES)
    assert s["command_jitter_mm"] == pytest.approx(expected_jitter, rel=4 * relative_sd)

    # Position error e_i = c_i − m_i. The jitter adds (I − H₀)n_i + (terms independent of
    # n_i), H₀ being how much of a new command the arm reaches within its own tick: the
    # servo target ramps to it over the tick, and a joint servo (M q̈ = kp(r − q) − kv q̇,
    # ω_n 44–122 rad/s) reaches 7–27 % of such a ramp by its end, so ‖H₀‖ ≤ 0.5. Jensen
    # over the independent terms: E|e| ≥ 0.5·σ·E|χ₃| = 0.115 mm.
    position_floor = 0.5 * POSITION_SIGMA_MM * MEAN_CHI3
    assert s["position_error_mm_mean"] > position_floor
    # The same argument with the orientation jitter's error (the quiet run) in the
    # independent terms: position jitter can only add error.
    assert s["position_error_mm_mean"] > quiet_run["position_error_mm_mean"]
    # Reference upper bound: an arm that holds the previous command (a pure one-tick
    # delay) errs by E|n_i − n_{i−1}| = √2·σ·E|χ₃| = 0.326 mm; moving part-way or
    # smoothing errs less. +15 %: the sample mean of 240 correlated |e| (CV 0.42). On top
    # of it, by the triangle inequality, the orientation jitter's share (the quiet run).
    one_tick_delay = math.sqrt(2) * POSITION_SIGMA_MM * MEAN_CHI3
    assert s["position_error_mm_mean"] < quiet_run["position_error_mm_mean"] + 1.15 * one_tick_delay

    # Orientation: the same two bounds with σ = 0.0289° per axis: 0.023° < e < 0.075°,
    # with the orientation jitter alone (quiet run) and with both.
    orientation_floor = 0.5 * ORIENTATION_SIGMA_DEG * MEAN_CHI3
    orientation_delay = 1.15 * math.sqrt(2) * ORIENTATION_SIGMA_DEG * MEAN_CHI3
    for run in (quiet_run, s):
        assert orientation_floor < run["orientation_error_deg_mean"] < orientation_delay


def test_without_noise_the_follower_reaches_the_command_exactly(noiseless_run, quiet_run):
    s = noiseless_run
    # No jitter: the command is constant over the dwell (only float rounding), and the
    # open-loop IK converges on it; what remains is the posture task's bias, which
    # `cartesian_controller.POSTURE_COST` puts at a few micrometres (< 5 µm); the tool task
    # weighs 1 rad as 1 m, so the same pull leaves < 5 µrad = 3e-4° of rotation.
    assert s["command_jitter_mm"] < 1e-9
    assert s["position_error_mm_mean"] < 5e-3
    assert s["orientation_error_deg_mean"] < 3e-4
    # Orientation jitter alone leaves the position command exact, but moving the tool about
    # its tip makes the arm err there too (Jensen, as in the default test): more error.
    assert quiet_run["command_jitter_mm"] < 1e-9
    assert quiet_run["position_error_mm_mean"] > s["position_error_mm_mean"]


def test_latency_is_the_pipeline_delay_plus_the_servo_lag(noiseless_run, default_run, monkeypatch):
    # Noise-free, the servo target lags the leader by exactly two ticks: frame k drives the
    # command of tick k+1, the queue and the IK reach it within that tick, and its servo
    # ramp ends at tick k+2, when the score times the tick's measurement. Scored with the
    # servo target (the IK's tool pose) in place of the measured pose: 2/60 s, up to the
    # µm the IK leaves (µm over the ~10 mm/s approach: µs).
    def servo_target_step(rig, leader):
        frame = step(rig, leader)
        target = {arm: Pose(*rig.sim.controller.commanded_tool_pose(arm)) for arm in ARMS}
        return dataclasses.replace(frame, measured=target)

    step = teleop_rig.TeleopRig.step
    monkeypatch.setattr(teleop_rig.TeleopRig, "step", servo_target_step)
    servo_target = noiseless()
    monkeypatch.undo()
    for arm in ARMS:
        assert servo_target["per_arm"][arm]["latency_s_mean"] == pytest.approx(2 * TICK_S, abs=1e-4)
    # The arm lags its servo target by ≥ 0 and by at most the slowest joint's ramp lag
    # (kv + b)/kp (35 ms, joint 2; the decelerating end of the move lags less).
    for arm in ARMS:
        servo_lag = (
            noiseless_run["per_arm"][arm]["latency_s_mean"]
            - servo_target["per_arm"][arm]["latency_s_mean"]
        )
        assert 0.0 <= servo_lag <= slowest_servo_lag_s(), arm
    # With jitter the follower enters the 0.5 mm ball earlier or later by its noise over
    # its approach speed there: 3σ = 0.43 mm over 8.8 mm/s (minimum jerk, 10(1 − s)³ of a
    # 1 cm move at 0.5 mm: 30·10 mm·(1 − s)²/1 s) is 49 ms.
    assert default_run["latency_s_mean"] == pytest.approx(noiseless_run["latency_s_mean"], abs=0.05)
    for arm in ARMS:
        assert math.isfinite(default_run["per_arm"][arm]["latency_s_mean"])


def test_latency_measures_the_tracker_latency(noiseless_run):
    # 0.1 s of tracker latency delivers frame k at tick k+6 instead of k+1: without noise
    # the follower's path is the same, five ticks later (the docking waits for the first
    # frame, and the arms rest meanwhile), so the latency grows by exactly 5/60 s.
    slow = noiseless(latency_s=0.1)
    added = slow["latency_s_mean"] - noiseless_run["latency_s_mean"]
    assert added == pytest.approx(5 / 60, abs=1e-4)


def test_filter_trades_jitter_for_latency(default_run, noiseless_run):
    # The 3 Hz low-pass is an EMA with α = 1 − exp(−2π·3/60) = 0.270 per tick.
    alpha = 1 - math.exp(-2 * math.pi * 3 / 60)
    filtered = tracking_eval.evaluate([*SEED_3, "--filter-hz", "3"])
    # Jitter: white noise through the EMA keeps α/(2 − α) of its variance; about a window
    # mean, an AR(1) with ρ = 1 − α keeps 1 − [(1+ρ)/(1−ρ) − 2ρ(1−ρᴺ)/(N(1−ρ)²)]/N = 0.899
    # of it, white noise (N − 1)/N: RMS ratio √(0.156·0.899/0.983) = 0.377. Relative sd:
    # 1/√(2·219) = 0.048 (N(1−ρ²)/(1+ρ²) = 18 dof per axis, 3 axes, 4 samples) with the
    # unfiltered estimate's 0.027; ±4 sd is ±0.22.
    rho = 1 - alpha
    kept = (
        1
        - ((1 + rho) / (1 - rho) - 2 * rho * (1 - rho**N_STEADY) / (N_STEADY * (1 - rho) ** 2))
        / N_STEADY
    )
    ratio = math.sqrt(alpha / (2 - alpha) * kept / ((N_STEADY - 1) / N_STEADY))
    measured = filtered["command_jitter_mm"] / default_run["command_jitter_mm"]
    assert measured == pytest.approx(ratio, rel=0.22)
    # Less jitter in the command, less for the follower to lag behind.
    assert filtered["position_error_mm_mean"] < default_run["position_error_mm_mean"]
    assert filtered["orientation_error_deg_mean"] < default_run["orientation_error_deg_mean"]
    # Latency: the EMA delays by (1 − α)/α ticks = 45 ms on average; near the end of a
    # minimum-jerk move the remaining distance is convex in time, so by Jensen the filtered
    # distance is at least the unfiltered one 45 ms earlier: it enters the ball ≥ 45 ms
    # later (noise-free runs, so jitter cannot move the crossing).
    noiseless_filtered = noiseless(filter_hz=3.0)
    added = noiseless_filtered["latency_s_mean"] - noiseless_run["latency_s_mean"]
    assert added >= (1 - alpha) / alpha * TICK_S


def test_crossing_time_interpolates_and_reports_never():
    times = np.arange(5) * 0.1
    assert crossing_time(times, np.array([5.0, 3.0, 2.0, 0.0, 0.0])) == pytest.approx(0.25)
    assert crossing_time(times, np.array([0.5, 3.0, 2.0, 0.0, 0.0])) == 0.0
    assert math.isnan(crossing_time(times, np.full(5, 2.0)))


def test_bad_trial_count_is_a_usage_error():
    with pytest.raises(SystemExit):
        tracking_eval.evaluate(["--n-trials", "0"])
