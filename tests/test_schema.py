"""The declared schema: strict types, the JSON Schema and key reference, the resolved config."""

import json
import math
import tomllib
from pathlib import Path

import pytest

from dmfftc import ConfigError
from dmfftc.cli import main
from dmfftc.scenario import SCENARIOS, load_scenario, scenario_from_dict
from dmfftc.scenario.dump import config_digest, scenario_to_dict, scenario_to_toml
from dmfftc.scenario.parts import ControllerConfig, EstimatorConfig, PlantConfig
from dmfftc.scenario.schema import json_schema, markdown_reference
from dmfftc.sensors import SensorConfig

ROOT = Path(__file__).resolve().parents[1]
BASE = {"theta0": [1.596, 2.341, 3.045, -2.498, -1.131, 0.77], "robot": {"preset": "jaco2"}}
BASE["trajectory"] = {"kind": "paper67"}


def test_docs_key_reference_is_generated_from_the_schema():
    text = (ROOT / "docs" / "scenario-keys.md").read_text()
    assert text == markdown_reference(), "run: dmfftc schema --markdown > docs/scenario-keys.md"


def test_schema_command_prints_the_json_schema(capsys):
    assert main(["schema"]) == 0
    schema = json.loads(capsys.readouterr().out)
    assert schema == json.loads(json.dumps(json_schema("scenario")))
    assert schema["additionalProperties"] is False
    assert {"robot", "trajectory", "theta0"} <= set(schema["required"])
    assert main(["schema", "sweep"]) == 0
    sweep = json.loads(capsys.readouterr().out)
    assert "solvers" in sweep["properties"] and sweep["additionalProperties"] is False


def test_every_part_table_of_the_schema_lists_the_dataclass_fields():
    import dataclasses

    defs = json_schema("scenario")["$defs"]
    for cls in (ControllerConfig, EstimatorConfig, PlantConfig, SensorConfig):
        props = set(defs[cls.__name__]["properties"])
        assert props == {f.name for f in dataclasses.fields(cls)}, cls.__name__


@pytest.mark.parametrize("name", sorted(SCENARIOS))
def test_resolved_config_round_trips_exactly(name):
    cfg = SCENARIOS[name]()
    back = scenario_from_dict(tomllib.loads(scenario_to_toml(cfg)))
    assert back == cfg  # dataclass equality: every field, floats bit-for-bit
    assert config_digest(back) == config_digest(cfg)


def test_digest_changes_with_any_setting_but_not_the_name():
    from dataclasses import replace

    cfg = SCENARIOS["paper-B"]()
    d = config_digest(cfg)
    assert config_digest(replace(cfg, name="other")) == d
    assert config_digest(cfg.with_overrides(duration=19.0)) != d
    assert config_digest(replace(cfg, theta0=(1.596, 2.341, 3.045, -2.498, -1.131, 0.7701))) != d
    assert config_digest(cfg.with_overrides(solver="lvi")) != d


def test_strict_types_ints_as_floats_but_no_bools_and_no_fractional_joints():
    slow = {"dt": 1, "duration": 20, "controller": {"mu1": 1}, "estimator": {"mu2": 1}}
    cfg = scenario_from_dict({**BASE, **slow})
    assert cfg.dt == 1.0 and isinstance(cfg.dt, float)  # TOML dt = 1 is 1.0 s
    for bad, match in (
        ({"dt": True}, "dt must be a number, got true"),
        ({"theta0": [True, 2.341, 3.045, -2.498, -1.131, 0.77]}, "theta0 entry 1 must be a number"),
        ({"faults": [{"kind": "lock", "joints": [3.5]}]}, "joints entry 1 must be an integer"),
        ({"paper_rmse_mm": "x"}, "paper_rmse_mm must be a number"),
        ({"controller": {"iterations": 5.0}}, "controller.iterations must be an integer"),
        ({"sensors": {"joint_noise": "0.1"}}, "sensors.joint_noise must be a number"),
    ):
        with pytest.raises(ConfigError, match=match):
            scenario_from_dict({**BASE, **bad})


def test_api_constructors_raise_one_line_config_errors():
    for make, match in (
        (lambda: ControllerConfig(mu1=True), "controller.mu1 must be a number"),
        (lambda: ControllerConfig(solvr="lvi"), "controller: unknown key 'solvr'; allowed: kind"),
        (lambda: EstimatorConfig(kind="magic"), "estimator 'magic' is unknown"),
        (lambda: PlantConfig(joints=("a", 1)), "plant.joints entry 2 must be"),
        (lambda: SensorConfig(camera_rate=math.nan), "sensors.camera_rate must be a finite"),
    ):
        with pytest.raises(ConfigError, match=match) as info:
            make()
        assert "\n" not in str(info.value)


def test_run_saves_config_toml_that_reproduces_the_run(tmp_path, capsys):
    out = tmp_path / "out"
    argv = ["run", "paper-E", "--duration", "1", "--joint-noise", "1e-4", "--seed", "7"]
    assert main([*argv, "--out", str(out), "--json"]) == 0
    first = json.loads(capsys.readouterr().out)
    assert (out / "config.toml").is_file() and (out / "summary.json").is_file()
    saved = tomllib.loads((out / "config.toml").read_text())
    from dmfftc.result_format import json_safe

    assert json_safe(saved) == first["config"]  # the same document (inf is null in JSON)
    assert first["config"]["sensors"]["joint_noise"] == 1e-4 and first["config"]["seed"] == 7
    assert main(["run", str(out / "config.toml"), "--json"]) == 0
    again = json.loads(capsys.readouterr().out)
    assert again["rmse_mm"] == pytest.approx(first["rmse_mm"], abs=1e-12, rel=0)
    assert again["max_error_mm"] == pytest.approx(first["max_error_mm"], abs=1e-12, rel=0)
    assert load_scenario(out / "config.toml") == load_scenario(out / "config.toml")
    assert scenario_to_dict(load_scenario(out / "config.toml"))["duration"] == 1.0


def _jsonschema_errors(doc, kind="scenario"):
    jsonschema = pytest.importorskip("jsonschema")
    validator = jsonschema.Draft202012Validator(json_schema(kind))
    return list(validator.iter_errors(doc))


@pytest.mark.parametrize("name", sorted(SCENARIOS))
def test_an_independent_validator_accepts_every_resolved_config(name):
    assert _jsonschema_errors(scenario_to_dict(SCENARIOS[name]())) == []


def test_an_independent_validator_accepts_the_example_files():
    for path in (ROOT / "examples").glob("*.toml"):
        doc = tomllib.loads(path.read_text())
        kind = "scenario" if "theta0" in doc else "sweep"
        assert _jsonschema_errors(doc, kind) == [], path.name


@pytest.mark.parametrize(
    "bad",
    [
        {"dt": True},
        {"dt": "1"},
        {"dt": -1.0},
        {"theta0": [True, 0.0]},
        {"seed": 1.5},
        {"seed": -1},
        {"detect": 1},
        {"colour": "red"},
        {"integrator": "rk4"},
        {"name": "a\nb"},
        {"controller": {"mu1": True}},
        {"controller": {"iterations": 2.5}},
        {"controller": {"kind": "mpc"}},
        {"controller": {"solvr": "lvi"}},
        {"estimator": {"babble_scheme": "back"}},
        {"sensors": {"camera_rate": 0.0}},
        {"plant": {"kind": "gazebo"}},
        {"faults": [{"kind": "lock", "joints": [3.5]}]},
        {"faults": [{"kind": "jam", "joints": [3]}]},
        {"trajectory": {"kind": "spiral"}},
        {"trajectory": {"kind": "circle", "radius": "x"}},
        {"trajectory": {"kind": "circle", "normal": [0.0, 1.0]}},
        {"robot": {"a": [True]}},
    ],
)
def test_the_json_schema_and_the_loader_refuse_the_same_documents(bad):
    doc = {**BASE, **bad}
    assert _jsonschema_errors(doc), bad  # an editor using the JSON Schema flags it ...
    with pytest.raises(ConfigError):  # ... and so does the loader
        scenario_from_dict(doc)
