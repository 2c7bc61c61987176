"""`quadcal log compare` for decisions: the near-zero rule for relative changes, better/worse by the metric
naming rule, `--fail-if` exit codes, and the warning when the runs ran different commands."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import pytest

from quadcal.record.compare import HIGHER, LOWER, metric_direction, relative_change

Cli = Callable[..., tuple[int, str, str]]
BASE = {"rms_attitude_error_rad": 0.028, "distance_m": 2.0, "mean_bias_rad": 0.0003, "qp_failures": 0,
        "iterations": 10, "mpc_solve_ms": {"p99": 2.0}}
CANDIDATE = {"rms_attitude_error_rad": 0.031, "distance_m": 2.5, "mean_bias_rad": -0.007, "qp_failures": 2,
             "iterations": 12, "mpc_solve_ms": {"p99": 1.5}}


@pytest.fixture
def runs(tmp_path: Path, run_log: Callable[..., Path]) -> Callable[..., tuple[str, str]]:
    """runs(base_command, candidate_command) -> folders of two logs with BASE and CANDIDATE metrics."""

    def make(base_command: str = "run-mpc", candidate_command: str = "run-mpc") -> tuple[str, str]:
        a = run_log(tmp_path / "a" / "run.mcap", params={}, metrics=BASE, pitch0_rad=0.1, command=base_command)
        b = run_log(tmp_path / "b" / "run.mcap", params={}, metrics=CANDIDATE, pitch0_rad=0.1,
                    command=candidate_command)
        return str(a.parent), str(b.parent)

    return make


@pytest.mark.parametrize("key, direction", [
    ("rms_attitude_error_rad", LOWER), ("tracking_error.roll", LOWER), ("com_uncertainty_mm", LOWER),
    ("qp_failures", LOWER), ("falls", LOWER), ("mpc_solve_ms.p99", LOWER), ("wall_time_s", LOWER),
    ("distance_m", HIGHER), ("balance_held_s", HIGHER),
    ("iterations", None), ("fall_time_s", None), ("fraction_of_limit.pitch", None), ("time_s", None),
])
def test_direction_by_naming_rule(key: str, direction: str | None) -> None:
    assert metric_direction(key) == direction


@pytest.mark.parametrize("base, value, expected", [
    (2.0, 2.5, 0.25), (-2.0, -2.5, -0.25), (0.1, 1.0, 9.0),  # |base| exactly a tenth of |value|: still shown
    (0.099, 1.0, None), (0.0003, -0.007, None), (0.0, 0.0, None), (0.0, 1.0, None), (1.0, 0.0, -1.0),
])
def test_relative_change_only_off_a_near_zero_base(base: float, value: float, expected: float | None) -> None:
    got = relative_change(base, value)
    assert got == pytest.approx(expected) if expected is not None else got is None


def test_json_rows_carry_changes_direction_and_verdict(runs, quadcal: Cli) -> None:
    code, out, err = quadcal("log", "compare", *runs(), "--json")
    assert code == 0 and err == ""
    rows = {r["key"]: r for r in json.loads(out)["rows"] if r["section"] == "metrics"}
    error = rows["rms_attitude_error_rad"]
    assert error["delta"][1] == pytest.approx(0.003) and error["percent"][1] == pytest.approx(300 / 28)
    assert (error["better"], error["verdict"]) == ("lower", [None, "worse"])
    assert rows["distance_m"]["verdict"] == [None, "better"] and rows["mpc_solve_ms.p99"]["verdict"][1] == "better"
    bias = rows["mean_bias_rad"]  # 0.0003 -> -0.007: absolute change only
    assert bias["delta"][1] == pytest.approx(-0.0073) and bias["percent"][1] is None and bias["better"] is None
    assert rows["qp_failures"]["percent"][1] is None and rows["qp_failures"]["verdict"][1] == "worse"
    assert rows["iterations"]["verdict"] == [None, None]


def test_text_shows_better_and_worse(runs, quadcal: Cli) -> None:
    code, out, _ = quadcal("log", "compare", *runs())
    assert code == 0
    line = next(s for s in out.splitlines() if s.startswith("metrics.rms_attitude_error_rad"))
    assert line.split()[1:] == ["0.028", "0.031", "(+0.003,", "+10.7%,", "worse)"]
    line = next(s for s in out.splitlines() if s.startswith("metrics.mean_bias_rad"))
    assert line.split()[1:] == ["0.0003", "-0.007", "(-0.0073)"]


@pytest.mark.parametrize("fail_if, code", [
    (["rms_attitude_error_rad>0.03"], 1), (["rms_attitude_error_rad>0.031"], 0),  # 0.031 is not above
    (["rms_attitude_error_rad>+10%"], 1), (["rms_attitude_error_rad>+11%"], 0),  # +10.7 %
    (["distance_m<2.6"], 1), (["distance_m<2.5"], 0), (["distance_m<-20%"], 0), (["distance_m<+30%"], 1),
    (["qp_failures>+1000%"], 1),  # from a zero base any increase is +inf %
    (["mean_bias_rad<-2000%"], 1),  # exact -2433 %, though not shown
    (["metrics.mpc_solve_ms.p99>1.6", "distance_m<2"], 0), (["iterations>11", "distance_m>3"], 1),
])
def test_fail_if_exit_codes(runs, quadcal: Cli, fail_if: list[str], code: int) -> None:
    argv = [arg for text in fail_if for arg in ("--fail-if", text)]
    got, out, err = quadcal("log", "compare", *runs(), "--json", *argv)
    assert got == code, err
    assert len(json.loads(out)["regressions"]) == code  # every case crosses at most one threshold
    if code:
        assert err.startswith("quadcal: error: regression: ") and err.count("\n") == 1 and " in b: " in err


def test_fail_if_bad_input_is_exit_2(runs, quadcal: Cli) -> None:
    a, b = runs()
    code, _, err = quadcal("log", "compare", a, b, "--fail-if", "rms_attitude_error_rad=0.1")
    assert code == 2 and "--fail-if: expected METRIC>X" in err and "Traceback" not in err
    code, _, err = quadcal("log", "compare", a, b, "--fail-if", "rms_atitude_error_rad>0.1")
    assert code == 2 and "metrics.rms_atitude_error_rad" in err and "did you mean 'rms_attitude_error_rad'" in err


def test_warns_when_the_runs_ran_different_commands(runs, quadcal: Cli) -> None:
    code, _, err = quadcal("log", "compare", *runs("drop-test", "run-mpc"))
    assert code == 0
    assert err == ("quadcal: warning: the runs ran different commands (a: drop-test, b: run-mpc); "
                   "their metrics measure different things\n")
