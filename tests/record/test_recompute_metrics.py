"""`quadcal log report` recomputes an experiment's metrics from its log's trace topics: for a short run, the
summary's metrics and the recomputed ones are equal to the last digit, except the set-up facts the experiment
names; experiments that do not rebuild their trace say so."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from quadcal.cli.main import main
from quadcal.experiments.registry import EXPERIMENTS, recompute_metrics
from quadcal.record.reader import read_log
from quadcal.record.report import MetricsCheck, flatten

CIMPC_SETUP = {"reference", "plan_delay_ms", "blas_threads", "machine_load_1min", "contact_force_source"}


def _quadcal(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    with pytest.raises(SystemExit) as info:
        main(list(argv))
    out, err = capsys.readouterr()
    return int(info.value.code or 0), out, err


# The MuJoCo run on the ideal plant: on the realistic one the CI-MPC trot safety-stops within 0.1 s today (issue 16).
@pytest.mark.parametrize("backend", [["--backend", "centroidal"], ["--backend", "mujoco", "--sim", "ideal"]])
def test_run_cimpc_metrics_recomputed_from_its_log_are_the_summarys(tmp_path: Path, capsys, backend) -> None:
    out = tmp_path / "run"
    code, _, err = _quadcal(capsys, "run-cimpc", *backend, "--duration", "0.6", "--out", str(out), "--quiet")
    assert code == 0, err
    summary = json.loads((out / "summary.json").read_text())
    code, stdout, err = _quadcal(capsys, "log", "report", str(out), "--out", str(tmp_path / "again"))
    assert code == 0, err
    logged = dict(flatten("", summary["metrics"]))
    n_setup = sum(key.split(".")[0] in CIMPC_SETUP for key in logged)  # a mapping counts once per leaf
    assert f"{len(logged) - n_setup} the same, 0 different, {n_setup} not recomputed" in stdout
    report = (tmp_path / "again" / "report.md").read_text()
    assert "## Metrics recomputed from the log" in report
    # the same check a second way: the registry's recomputation against the summary's values, key by key
    check = recompute_metrics("run-cimpc", out / "run.mcap", summary["params"],
                              _resolved_profile(out / "run.mcap"))
    assert check.recomputed is not None and set(check.not_recomputed) == CIMPC_SETUP
    recomputed = dict(flatten("", check.recomputed))
    assert set(recomputed) == {key for key in logged if key.split(".")[0] not in CIMPC_SETUP}
    assert all(recomputed[k] == logged[k] for k in recomputed), {k for k in recomputed if recomputed[k] != logged[k]}
    # the trace holds every policy tick: as many as the plans the policy recorded on /cimpc
    assert summary["metrics"]["policy_ticks"] == read_log(out / "run.mcap").channels["/cimpc"].message_count


def _resolved_profile(log_path: Path) -> dict:
    from quadcal.record.summarize import PROFILE, summarize

    return json.loads(summarize(log_path).metadata[PROFILE]["resolved"])


def test_a_recomputed_metric_that_differs_is_reported_as_different() -> None:
    check = MetricsCheck({"a": 1.0, "b": {"c": 2.0}}, {"d": "set-up"}, "note")
    rows = check.compare({"a": 1.0, "b": {"c": 2.0000000001}, "d": 5, "e": None})
    assert [(k, verdict) for k, _, _, verdict in rows] == [
        ("a", "same"), ("b.c", "differs"), ("d", "not recomputed: set-up"),
        ("e", "not recomputed: not in the trace metrics")]


REBUILT = {"run-cimpc", "drop-test", "run-mpc", "beam-walk", "calibrate-com", "excite-inertia"}  # rebuild traces


@pytest.mark.parametrize("command", sorted(EXPERIMENTS))
def test_without_a_trace_the_metrics_are_not_recomputed_and_the_note_says_why(command: str, tmp_path: Path) -> None:
    _, params_class = EXPERIMENTS[command].load()
    from quadcal.experiments.runner import plain
    from quadcal.profile import load_profile

    check = recompute_metrics(command, tmp_path / "none.mcap", plain(params_class()),
                              load_profile("a1_rw").resolved_dict())
    assert check.recomputed is None
    if command in REBUILT:
        assert check.note == f"Metrics not recomputed: {tmp_path / 'none.mcap'}: log file not found."
    else:
        assert check.note == (f"Metrics not recomputed: {EXPERIMENTS[command].module} does not rebuild its trace "
                              "from a log.")
