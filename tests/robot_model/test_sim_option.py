"""`--sim realistic|ideal` through the CLI: the default is realistic, the drawn values reach the summary and the
log (and `log compare`), the seed reproduces them, and --sim is refused where nothing is simulated."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from quadcal.cli.main import main
from quadcal.record.compare import compare_logs
from quadcal.record.summarize import summarize


def _run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    capsys.readouterr()
    with pytest.raises(SystemExit) as info:
        main(list(argv))
    out, err = capsys.readouterr()
    return int(info.value.code or 0), out, err


DROP = ("drop-test", "--height", "0.3", "--json", "--quiet")


def test_realistic_is_the_default_and_its_draw_is_logged(capsys, tmp_path: Path) -> None:
    runs = {}
    for label, extra in (("default", ()), ("seed1", ("--seed", "1")), ("ideal", ("--sim", "ideal"))):
        code, out, err = _run(capsys, *DROP, *extra, "--out", str(tmp_path / label))
        assert code == 0, err
        runs[label] = json.loads(out)
    default, seed1, ideal = runs["default"], runs["seed1"], runs["ideal"]
    assert default["sim"]["sim"] == "realistic" and ideal["sim"] == {"sim": "ideal"}
    assert default["sim"]["seed"] == 0 and seed1["sim"]["seed"] == 1
    assert default["sim"]["draw"] != seed1["sim"]["draw"]
    assert set(default["timing"]) >= {"deadline_misses", "commands_dropped", "compute_ms_median"}
    logged = summarize(tmp_path / "default" / "run.mcap").metadata["sim"]
    assert json.loads(logged["draw"]) == default["sim"]["draw"]
    rows = {(r.section, r.key): r.values
            for r in compare_logs([tmp_path / "default" / "run.mcap", tmp_path / "seed1" / "run.mcap"]).rows}
    assert rows[("sim", "seed")] == [0, 1]
    assert rows[("sim", "draw.ground_friction")] == [default["sim"]["draw"]["ground_friction"],
                                                     seed1["sim"]["draw"]["ground_friction"]]


def test_sim_with_a_backend_that_simulates_nothing_is_one_line_exit_2(capsys, tmp_path: Path) -> None:
    code, out, err = _run(capsys, "run-cimpc", "--backend", "centroidal", "--sim", "ideal", "--out",
                          str(tmp_path / "c"))
    assert code == 2 and out == ""
    assert err == "quadcal: error: --sim: only --backend mujoco simulates the robot (got --backend centroidal)\n"


def test_an_unknown_sim_is_a_usage_error(capsys) -> None:
    code, _, err = _run(capsys, "drop-test", "--sim", "perfect")
    assert code == 2 and err.count("\n") == 1 and "--sim" in err and "realistic" in err
