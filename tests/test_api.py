"""The public Python path (:func:`dmfftc.simulate`, ``Result.plot``) is the CLI's path."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import dmfftc
import dmfftc.engine as engine
from dmfftc import ConfigError, get_scenario
from dmfftc.cli import main
from dmfftc.compare import compare
from dmfftc.plant.kinematic import KinematicPlant
from dmfftc.simulation import simulate as simulate_readable


def _spy(monkeypatch: pytest.MonkeyPatch) -> list[str]:
    calls: list[str] = []
    fast, readable = engine.simulate_fast, simulate_readable

    def spy_fast(config):  # type: ignore[no-untyped-def]
        calls.append("fast")
        return fast(config)

    def spy_readable(config, plant=None):  # type: ignore[no-untyped-def]
        calls.append("readable")
        return readable(config, plant)

    monkeypatch.setattr(engine, "simulate_fast", spy_fast)
    monkeypatch.setattr("dmfftc.simulation.simulate", spy_readable)
    monkeypatch.setattr(engine, "warm_readable", lambda config: 0.0)  # its 2-step run
    return calls


def test_simulate_takes_the_fast_loop_when_it_supports_the_scenario(monkeypatch):
    calls = _spy(monkeypatch)
    cfg = get_scenario("paper-B").with_overrides(duration=0.2)
    res = dmfftc.simulate(cfg)
    assert calls == ["fast"]
    ref = simulate_readable(cfg)  # and the result is the readable loop's (to 1e-9)
    assert float(np.max(np.abs(res.theta - ref.theta))) <= 1e-9
    assert float(np.max(np.abs(res.r_e - ref.r_e))) <= 1e-9


def test_simulate_falls_back_to_the_readable_loop(monkeypatch):
    calls = _spy(monkeypatch)
    cfg = get_scenario("paper-B").with_overrides(duration=0.05)
    dmfftc.simulate(cfg.with_overrides(solver="qpsolvers:daqp"))  # a solver it does not mirror
    assert calls == ["readable"]
    dmfftc.simulate(cfg, KinematicPlant(cfg.robot))  # an external plant
    dmfftc.simulate(cfg, engine="readable")
    assert calls == ["readable"] * 3


def test_simulate_rejects_bad_engine_choices():
    cfg = get_scenario("paper-B").with_overrides(duration=0.05)
    with pytest.raises(ConfigError, match="engine must be one of auto, fast, readable"):
        dmfftc.simulate(cfg, engine="turbo")
    with pytest.raises(ConfigError, match="engine 'fast' drives its own kinematic plant"):
        dmfftc.simulate(cfg, KinematicPlant(cfg.robot), engine="fast")
    with pytest.raises(ConfigError, match="supports the solvers exact, lvi"):
        dmfftc.simulate(cfg.with_overrides(solver="qpsolvers:daqp"), engine="fast")


def test_result_plot_writes_the_figures_of_run_out(tmp_path: Path, capsys):
    assert main(["run", "paper-F", "--duration", "0.3", "--out", str(tmp_path / "cli")]) == 0
    res = dmfftc.simulate(get_scenario("paper-F").with_overrides(duration=0.3))
    written = res.plot(tmp_path / "py")
    cli_pngs = sorted(p.name for p in (tmp_path / "cli").glob("*.png"))
    assert sorted(p.name for p in written.values()) == cli_pngs
    assert sorted(p.name for p in (tmp_path / "py").glob("*.png")) == cli_pngs
    assert "stroboscopic.png" in cli_pngs and len(cli_pngs) == 6


def test_json_names_the_controller_and_a_model_jacobian(capsys):
    assert main(["run", "paper-D", "--duration", "0.05", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert (d["controller"], d["estimator"]) == ("model-based", "model")
    assert main(["run", "paper-B", "--duration", "0.05", "--json", "--estimator", "ds2"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert (d["controller"], d["estimator"]) == ("model-free", "ds2")


def test_compare_defaults_to_the_scenarios_controller(capsys):
    cfg = get_scenario("paper-D").with_overrides(duration=0.1)
    rows, _ = compare(cfg)
    assert [(r.controller, r.estimator) for r in rows] == [("model-based", "model")]
    # the same run as the scenario itself, not paper-B's model-free one
    own = dmfftc.simulate(cfg)
    assert rows[0].rmse_mm == pytest.approx(own.rmse_mm, rel=1e-9)
    free = dmfftc.simulate(cfg.with_overrides(controller="model-free"))
    assert abs(rows[0].rmse_mm - free.rmse_mm) > 1e-3 * free.rmse_mm
    assert main(["compare", "paper-D", "--duration", "0.1"]) == 0
    assert "| model-based/exact | model-based | (model) |" in capsys.readouterr().out


def test_short_run_does_not_quote_the_papers_rmse():
    short = dmfftc.simulate(get_scenario("paper-B").with_overrides(duration=0.5))
    assert "paper" not in short.summary().splitlines()[1]
    assert short.to_dict()["paper_rmse_mm"] == 0.0002  # the JSON key keeps its value


def test_compare_overlay_marks_coinciding_runs_and_leaves_zero_out():
    from dmfftc.compare import plot_overlay

    cfg = get_scenario("paper-D").with_overrides(duration=0.2)
    rows, results = compare(cfg, controllers=["model-free", "model-based", "pseudoinverse"])
    fig = plot_overlay(results, [r.label for r in rows])
    fig.draw_without_rendering()
    ax = fig.axes[0]
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    # with no bound active the model-based QP and the pseudoinverse give the same motion
    a, b = results[1].error_mm, results[2].error_mm
    assert np.max(np.abs(a - b)) <= 0.01 * np.max(a)
    assert labels[2] == "pseudoinverse (≈ model-based/exact)"
    assert labels[0] == "ds1/exact"  # the model-free run differs from both
    first = np.asarray(ax.get_lines()[0].get_ydata(), dtype=float)
    assert np.isnan(first[0]) and results[0].error_mm[0] == 0.0  # t = 0 left out, not 1e-9
    assert {p.get_gid() for p in ax.patches} == {"fault:3:locked:0"}
    assert ax.get_legend().get_window_extent().x0 >= ax.get_window_extent().x1 - 1e-6
