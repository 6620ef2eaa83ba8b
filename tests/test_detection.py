"""Closed-loop detection (--detect): paper-H, no false alarm, transitions, JSON events."""

import json
from dataclasses import replace

import numpy as np
import pytest

from dmfftc import simulate
from dmfftc.cli import main
from dmfftc.estimator import make_estimator
from dmfftc.estimator.filtered import FilteredEstimator
from dmfftc.scenario import get_scenario


def test_paper_h_detects_theta3_within_the_papers_latency():
    res = simulate(get_scenario("paper-H"))
    (ev,) = res.detections
    assert ev.joint == 3 and ev.kind == "locked" and ev.onset_s == 12.0
    assert ev.latency_s is not None and 0 < ev.latency_s <= 0.005  # paper: 0.023 s
    assert res.rmse_mm <= 0.0012
    # from the detection on, θ3 only receives the small recovery probes
    k = round(ev.detected_s / res.config.dt)
    probe = max(0.01, 3 * 1e-4)
    assert np.abs(res.command[k:-1, 2]).max() <= probe + 1e-15
    assert np.all(res.command[k : k + 900, 2] == 0.0)  # no probe in the first second
    assert res.believed_locked is not None and res.believed_locked[k:, 2].all()
    assert not res.believed_locked[:k, 2].any()


def test_paper_h_with_the_papers_observer_alone():
    cfg = get_scenario("paper-H")
    res = simulate(replace(cfg, observer=replace(cfg.observer, fast_lock=False)))
    (ev,) = res.detections
    assert ev.joint == 3 and ev.latency_s is not None and ev.latency_s <= 0.023
    assert res.sigma_hat is not None and res.sigma_hat[-1, 2] < 0.2


def test_healthy_run_detects_nothing():
    res = simulate(get_scenario("paper-A").with_overrides(detect=True, duration=10.0))
    assert res.detections == []
    assert res.sigma_hat is not None
    assert np.abs(res.sigma_hat[-1, :5] - 1.0).max() < 0.05


@pytest.mark.parametrize("name", ["paper-E", "paper-G"])
def test_transitions_track_within_3x_of_the_faults_given(name):
    told = simulate(get_scenario(name))
    found = simulate(get_scenario(name).with_overrides(detect=True))
    assert found.rmse_mm <= 3 * told.rmse_mm, (found.rmse_mm, told.rmse_mm)
    locked = {(e.joint, e.onset_s) for e in found.detections if e.kind == "locked"}
    expected = {(3, 10.0), (4, 20.0), (5, 20.0)} if name == "paper-E" else {(3, 8.0), (4, 12.0)}
    assert locked == expected
    assert all(lm["max_motion_rad"] <= 1e-12 for lm in found.locked_motion())


def test_degraded_joint_shows_a_partial_condition():
    from dmfftc.faults import Fault

    cfg = get_scenario("paper-A").with_overrides(detect=True, duration=8.0)
    cfg = replace(cfg, faults=(Fault("degrade", (3,), 2.0, effectiveness=0.4),))
    res = simulate(cfg)
    deg = [e for e in res.detections if e.kind == "degraded"]
    assert deg and deg[0].joint == 3
    assert abs(deg[0].effectiveness - 0.4) < 0.05
    assert res.sigma_hat is not None and abs(res.sigma_hat[-1, 2] - 0.4) < 0.05
    # the 0.1 s persistence of a degradation costs some tracking before it is believed
    assert res.rmse_mm < 0.05


def test_json_summary_lists_the_detections(capsys):
    assert main(["run", "paper-H", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["detect"] is True
    (ev,) = d["detections"]
    assert {"joint", "onset_s", "detected_s", "kind"} <= set(ev)
    assert ev["joint"] == 3 and ev["kind"] == "locked" and ev["onset_s"] == 12.0


def test_prefilter_keeps_a_static_map_and_smooths_noise():
    rng = np.random.default_rng(0)
    M = rng.normal(size=(3, 6))
    dt = 1e-3
    est = FilteredEstimator(make_estimator("kalman", dt), dt, 0.005)
    freqs = 1.1 * np.array([1, 1.7, 2.3, 3.1, 4.3, 5.9])
    t = np.arange(0, 20.0, dt)
    q = 0.2 * np.sin(2 * np.pi * np.outer(t, freqs) + np.arange(6))
    est.reset(np.zeros((3, 6)), q[0], M @ q[0])
    for k in range(1, len(t)):
        est.update(q[k] + 1e-5 * rng.normal(size=6), M @ q[k])
    # a linear map commutes with the filter: the estimate is M despite the noise
    assert np.abs(est.J - M).max() < 0.05 * np.abs(M).max()
