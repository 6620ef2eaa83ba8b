"""`dmfftc list`: aligned, and naming every kind of component a user can choose."""

from __future__ import annotations


def test_list_is_aligned_and_names_controllers_plants_and_backends(capsys) -> None:
    from dmfftc.cli import main
    from dmfftc.scenario import SCENARIOS
    from dmfftc.solver import available_solvers

    assert main(["list"]) == 0
    lines = capsys.readouterr().out.splitlines()
    rows = [ln for ln in lines if ln.startswith("  ") and ln.split()[0] in SCENARIOS]
    assert len(rows) == len(SCENARIOS)
    columns = {len(ln) - len(ln[2:].split(" ", 1)[1].lstrip()) for ln in rows}
    assert len(columns) == 1  # every description starts in the same column
    keyed = {ln.split(":")[0].strip(): ln.split(":", 1)[1] for ln in lines if not ln[:1].isspace()}
    assert {"controllers", "solvers", "estimators", "plants", "robots"} <= set(keyed)
    assert "model-free" in keyed["controllers"] and "pseudoinverse" in keyed["controllers"]
    assert "kinematic" in keyed["plants"] and "mujoco" in keyed["plants"]
    for name in available_solvers():
        assert name in keyed["solvers"]
