"""Every bad input is one line and exit 2, through the CLI entry point, within 5 s: out-of-range and NaN
values, times outside the run, special and binary files, files past the size, nesting and alias caps,
duplicate keys, sweeps past their cap; and hypothesis-generated YAML trees and byte strings into the run-file
and profile loaders never end in a traceback."""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from quadcal import yaml_text
from quadcal.sweep import MAX_POINTS

Cli = Callable[..., tuple[int, str, str]]
INPUT_ERROR_S = 5.0


def _bad(quadcal: Cli, *argv: str) -> str:
    """Run the CLI; assert exit 2 with one line on stderr, nothing on stdout, within INPUT_ERROR_S; the line."""
    start = time.perf_counter()
    code, out, err = quadcal(*argv)
    elapsed = time.perf_counter() - start
    assert code == 2, (code, err)
    assert out == "" and err.count("\n") == 1 and err.startswith("quadcal: error: "), err
    assert elapsed < INPUT_ERROR_S
    return err


def _runfile(tmp_path: Path, text: str, name: str = "run.yaml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


DROP = "command: drop-test\nprofile: a1_rw\n"
MPC = "command: run-mpc\nprofile: a1_rw\nparams: {duration: 6, push_n: 100}\n"
CIMPC = "command: run-cimpc\nprofile: a1\nparams: {push_n: 20, duration: 3}\n"
BEAM = "command: beam-walk\nprofile: a1_rw\n"


@pytest.mark.parametrize("text, assignment, needle", [
    (DROP, "height=5", "--height: expected a number in [0.05, 3] m, got 5"),
    (DROP, "pitch=.nan", "--pitch: expected a number in [-1.2, 1.2] rad, got nan"),
    (DROP, "roll=.nan", "--roll: expected a number in [-1.2, 1.2] rad, got nan"),
    (DROP, "seed=-1", "--seed: expected a whole number 0 to 2^63 - 1, got -1"),
    (MPC, "push_n=.nan", "--push-n: expected a number in [-5000, 5000] N, got nan"),
    (MPC, "speed=.nan", "--speed: expected a number in [-2, 2] m/s, got nan"),
    (MPC, "yaw_rate=-2.5", "--yaw-rate: expected a number in [-2, 2] rad/s, got -2.5"),
    (MPC, "push_point=[0, .nan, 0]", "--push-point: expected each value in [-0.5, 0.5] m, got 0 nan 0"),
    (MPC, "mpc_rate=.nan", "--mpc-rate: expected a number in (0, 10000] Hz, got nan"),
    (MPC, "push_at_s=-0.1", "--push-at-s: expected a number in [0, 600] s, got -0.1"),
    (MPC, "push_at_s=5.96", "--push-at-s: expected the 0.05 s push within the 6 s run, 0 to 5.95 s, got 5.96"),
    (MPC, "push_every_s=[2, 1]", "--push-every-s: expected MIN ≤ MAX, got 2 1"),
    (CIMPC, "push_at_s=.nan", "--push-at-s: expected a number in [0, 600] s, got nan"),
    (CIMPC, "push_at_s=2.95", "--push-at-s: expected the 0.1 s push within the 3 s run, 0 to 2.9 s, got 2.95"),
    (BEAM, "com_error_mm=.nan", "--com-error-mm: expected a number in [-50, 50] mm, got nan"),
    (BEAM, "seed=-1", "--seed: expected a whole number 0 to 2^63 - 1, got -1"),
])
def test_run_check_runs_the_experiments_own_checks(tmp_path: Path, quadcal: Cli, text: str, assignment: str,
                                                   needle: str) -> None:
    path = _runfile(tmp_path, text)
    err = _bad(quadcal, "run", str(path), "--check", "--set", assignment)
    assert err.startswith(f"quadcal: error: {path}: ") and needle in err


def test_the_bounds_are_inclusive_and_good_values_check_out(tmp_path: Path, quadcal: Cli) -> None:
    for name, text in (("mpc", MPC.replace("push_n: 100", "push_n: 100, push_at_s: 5.95, mpc_rate: 10000, "
                                           "push_point: [0.5, -0.5, 0]")),
                       ("drop", DROP + "params: {pitch: 1.2, roll: -1.2, height: 3}\n"),
                       ("cimpc", CIMPC.replace("duration: 3", "duration: 3, push_at_s: 2.9"))):
        code, out, err = quadcal("run", str(_runfile(tmp_path, text, f"{name}.yaml")), "--check")
        assert code == 0 and ": ok: quadcal " in out, err


def test_sweep_check_checks_every_point(tmp_path: Path, quadcal: Cli) -> None:
    path = _runfile(tmp_path, DROP + "sweep:\n  grid: {pitch: [0.1, 5, 0.2]}\n")
    err = _bad(quadcal, "sweep", str(path), "--check", "--out", str(tmp_path / "out"))
    assert f"{path}: sweep point pitch-5_" in err and "--pitch: expected a number in [-1.2, 1.2] rad, got 5" in err
    assert not (tmp_path / "out").exists()
    path.write_text(DROP + "sweep:\n  grid: {pitch: [0.1, 0.2]}\n  seeds: 2\n")
    code, out, err = quadcal("sweep", str(path), "--check", "--out", str(tmp_path / "out"))
    assert code == 0 and out == f"{path}: ok: sweep of 4 runs\n", err
    assert not (tmp_path / "out").exists()


def test_emulate_refuses_bad_world_and_seed_before_it_binds(quadcal: Cli) -> None:
    assert "--height: expected 0 to 3 m, got -1" in _bad(quadcal, "emulate", "--height", "-1", "--bind", "127.0.0.1:0")
    assert "--seed: expected a whole number" in _bad(quadcal, "emulate", "--seed", "-1", "--bind", "127.0.0.1:0")
    assert "--pitch: expected a number in [-1.2, 1.2] rad, got nan" in _bad(quadcal, "emulate", "--pitch", "nan",
                                                                          "--bind", "127.0.0.1:0")


def test_sweep_past_its_cap_is_refused_before_any_point_is_made(tmp_path: Path, quadcal: Cli) -> None:
    path = _runfile(tmp_path, DROP + "sweep:\n  grid: {pitch: [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0]}\n"
                    "  seeds: 100000\n")
    err = _bad(quadcal, "sweep", str(path), "--check")
    assert f"1000000 points, more than the cap of {MAX_POINTS} runs" in err


def _nested(depth: int) -> str:
    return "a: " + "[" * depth + "]" * depth + "\n"


def _laughs(levels: int) -> str:
    """A billion-laughs document: each level a list of nine aliases of the one before."""
    lines = ['l0: &l0 "lol"']
    lines += [f"l{i}: &l{i} [" + ", ".join([f"*l{i - 1}"] * 9) + "]" for i in range(1, levels + 1)]
    return "\n".join(lines) + f"\ncommand: drop-test\ndescription: *l{levels}\n"


@pytest.mark.parametrize("text, needle", [
    (DROP + "profile: a1\n", "duplicate key 'profile' (first at line 2)"),
    (DROP + "params: {pitch: 0.1, pitch: 0.2}\n", "duplicate key 'pitch'"),
    (_nested(20_000), f"nested deeper than {yaml_text.MAX_DEPTH} levels (the cap)"),
    (_laughs(9), f"more than {yaml_text.MAX_NODES} values once its aliases are expanded (the cap)"),
    ("command: &c [drop-test, *c]\n", "an alias refers to a value that contains it"),
    ("command: drop-test\nx: " + "9" * 5000 + "\n", "not valid YAML"),
    ("command: drop-test\n# " + "x" * yaml_text.MAX_FILE_BYTES + "\n", "larger than 64 KiB (the cap)"),
    ("command: drop-test\ndescription: [" + "x" * 500 + "]\n", "description: expected a string, got ['xxx"),
])
def test_bad_yaml_is_one_line(tmp_path: Path, quadcal: Cli, text: str, needle: str) -> None:
    path = _runfile(tmp_path, text)
    err = _bad(quadcal, "run", str(path), "--check")
    assert err.startswith(f"quadcal: error: {path}: ") and needle in err
    assert len(err) < 300  # no value echoed whole


def test_profile_with_duplicate_keys_is_refused(tmp_path: Path, quadcal: Cli) -> None:
    profile = _runfile(tmp_path, "inherits: a1\nname: twice\nname: again\n", "p.yaml")
    run = _runfile(tmp_path, f"command: drop-test\nprofile: {profile}\n")
    assert f"{profile}: not valid YAML at line 3, column 1: duplicate key 'name'" in _bad(quadcal, "run", str(run),
                                                                                        "--check")


@pytest.mark.parametrize("kind", ["fifo", "directory", "device", "binary"])
def test_special_and_binary_files_are_refused_without_reading(tmp_path: Path, quadcal: Cli, kind: str) -> None:
    path = tmp_path / "special.yaml"
    if kind == "fifo":
        os.mkfifo(path)  # no writer: a plain open would block forever
    elif kind == "directory":
        path.mkdir()
    elif kind == "binary":
        path.write_bytes(b"command: drop-test\n\xff\xfe\x00\x01")
    needle = {"fifo": "is a FIFO, expected a regular file", "directory": "is a directory, expected a regular file",
              "device": "is a character device, expected a regular file",
              "binary": "is not UTF-8 text (byte 0xff at offset 19)"}[kind]
    target = Path("/dev/null") if kind == "device" else path
    if kind == "directory":  # click's own check of the FILE argument: a usage error
        code, _, err = quadcal("run", str(target), "--check")
        assert code == 2 and "is a directory" in err
    else:
        assert f"{target}: run file {needle}" in _bad(quadcal, "run", str(target), "--check")
    run = _runfile(tmp_path, f"command: drop-test\nprofile: {target}\n")
    assert f"{target}: profile {needle}" in _bad(quadcal, "run", str(run), "--check")


# YAML trees: scalars of every kind YAML has, in lists and string-keyed mappings a few levels deep.
_SCALARS = st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=12)
_TREES = st.recursive(_SCALARS, lambda inner: st.lists(inner, max_size=4)
                      | st.dictionaries(st.text(max_size=8), inner, max_size=4), max_leaves=20)
_KEYS = st.sampled_from(["command", "profile", "params", "sweep", "description", "backend", "name", "inherits",
                         "limits", "gains", "wheels", "height", "pitch"])
_DOCUMENTS = st.dictionaries(_KEYS, _TREES, max_size=5) | _TREES
_FUZZ = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])


def _never_a_traceback(quadcal: Cli, *argv: str) -> tuple[int, str]:
    start = time.perf_counter()
    code, _, err = quadcal(*argv)  # an exception other than SystemExit fails the test here
    assert time.perf_counter() - start < INPUT_ERROR_S
    assert code in (0, 2), err
    if code == 2:
        assert err.count("\n") == 1 and err.startswith("quadcal: error: "), err
    return code, err


@_FUZZ
@given(tree=_DOCUMENTS)
def test_generated_run_files_never_end_in_a_traceback(tmp_path: Path, quadcal: Cli, tree: object) -> None:
    path = _runfile(tmp_path, yaml.safe_dump({"command": "drop-test", **tree} if isinstance(tree, dict) else tree))
    _never_a_traceback(quadcal, "run", str(path), "--check")


@_FUZZ
@given(tree=_DOCUMENTS)
def test_generated_profiles_never_end_in_a_traceback(tmp_path: Path, quadcal: Cli, tree: object) -> None:
    profile = _runfile(tmp_path, yaml.safe_dump({"inherits": "a1", **tree} if isinstance(tree, dict) else tree),
                       "profile.yaml")
    run = _runfile(tmp_path, f"command: drop-test\nprofile: {profile}\nparams: {{no_wheels: true}}\n")
    code, err = _never_a_traceback(quadcal, "run", str(run), "--check")
    assert code == 0 or f"{profile}: " in err


@_FUZZ
@given(data=st.binary(max_size=200))
def test_generated_bytes_never_end_in_a_traceback(tmp_path: Path, quadcal: Cli, data: bytes) -> None:
    path = tmp_path / "bytes.yaml"
    path.write_bytes(data)
    code, err = _never_a_traceback(quadcal, "run", str(path), "--check")
    assert code == 2 and f"{path}: " in err  # no byte string of this size is a valid run file
    run = _runfile(tmp_path, f"command: drop-test\nprofile: {path}\n")
    code, err = _never_a_traceback(quadcal, "run", str(run), "--check")
    assert code == 2 and f"{path}: " in err
