"""The model-based and pseudoinverse baselines, paper-D, and ``compare``."""

from dataclasses import replace

import numpy as np
import pytest

from dmfftc import ConfigError, simulate
from dmfftc.cli import main
from dmfftc.compare import compare, parse_solver
from dmfftc.scenario import get_scenario
from dmfftc.scenario.paper import biased_jaco2

THETA0 = np.array([1.596, 2.341, 3.045, -2.498, -1.131, 0.77])


def test_biased_model_moves_the_end_effector_as_noted():
    # NOTES.md: the Sec. VI-D bias moves the modelled end-effector by about
    # [-0.0076, 0.0020, -0.0008] m at θ(0)
    true = get_scenario("paper-A").robot
    np.testing.assert_allclose(
        biased_jaco2().position(THETA0) - true.position(THETA0),
        [-0.0076, 0.0020, -0.0008],
        atol=1e-4,
    )


def test_model_based_with_a_perfect_model_tracks_like_the_model_free():
    cfg = get_scenario("paper-B").with_overrides(duration=5.0)
    free = simulate(cfg)
    perfect = simulate(replace(cfg, model=None).with_overrides(controller="model-based"))
    assert perfect.rmse_mm < 2 * free.rmse_mm + 1e-6


@pytest.mark.parametrize("name", ["paper-D", "paper-D2"])
def test_model_free_beats_the_biased_model_by_20x(name):
    cfg = get_scenario(name).with_overrides(duration=10.0)
    biased = simulate(cfg)
    free = simulate(cfg.with_overrides(controller="model-free"))
    assert biased.config.controller.kind == "model-based"
    assert free.rmse_mm * 20 <= biased.rmse_mm
    for res in (biased, free):
        assert all(lm["max_motion_rad"] <= 1e-12 for lm in res.locked_motion())


def test_open_loop_model_based_error_is_the_model_offset():
    cfg = get_scenario("paper-D").with_overrides(duration=2.0)
    open_loop = simulate(replace(cfg, controller=replace(cfg.controller, feedback="model")))
    # without end-effector feedback the robot carries the model's ~7.9 mm offset
    assert 5.0 < open_loop.error_mm[-1] < 10.0


def test_pseudoinverse_keeps_locked_joints_still_and_tracks_with_a_true_model():
    cfg = replace(get_scenario("paper-C"), model=None).with_overrides(
        controller="pseudoinverse", duration=5.0
    )
    res = simulate(cfg)
    assert np.all(res.command[:, [2, 4]] == 0.0)
    assert res.rmse_mm < 0.001
    # its residual is the task-space one: Jθ̇ = d met while no bound saturates
    assert np.median(res.residual[:-1]) < 1e-12


def test_compare_runs_every_combination():
    cfg = get_scenario("paper-B").with_overrides(duration=1.0)
    rows, results = compare(
        cfg,
        controllers=["model-free", "model-based"],
        estimators=["ds1", "ds2"],
        solvers=["exact", "lvi:5"],
    )
    labels = [r.label for r in rows]
    # model-free: 2 estimators × 2 solvers; model-based: 2 solvers (no estimator)
    assert labels == [
        "ds1/exact",
        "ds1/lvi×5",
        "ds2/exact",
        "ds2/lvi×5",
        "model-based/exact",
        "model-based/lvi×5",
    ]
    assert results[1].config.controller.iterations == 5
    assert all(np.isfinite(r.rmse_mm) and r.step_us > 0 for r in rows)


def test_compare_names_fail_before_running():
    cfg = get_scenario("paper-B")
    with pytest.raises(ConfigError, match="controller 'mpc' is unknown"):
        compare(cfg, controllers=["mpc"])
    with pytest.raises(ConfigError, match="lvi:N"):
        parse_solver("lvi:zero")


def test_compare_cli_writes_table_and_figure(tmp_path, capsys):
    out = tmp_path / "cmp"
    code = main(
        [
            "compare",
            "paper-D",
            "--duration",
            "0.5",
            "--controllers",
            "model-free,model-based,pseudoinverse",
            "--solvers",
            "exact",
            "--out",
            str(out),
        ]
    )
    assert code == 0
    table = capsys.readouterr().out
    assert "| ds1/exact |" in table and "| pseudoinverse |" in table
    names = {p.name for p in out.iterdir()}
    assert names == {"compare.csv", "compare.md", "errors.png", "config.toml"}
    assert main(["compare", "paper-D", "--solvers", "nope"]) == 2
