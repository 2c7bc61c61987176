"""`--write-profile` never replaces the input profile or a profile it inherits (a cycle, or a changed parent),
and an existing file only with --force; the refusal comes before the run (one line, exit 2, no run folder)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest

from quadcal.cli.main import main
from quadcal.errors import InputError
from quadcal.output_paths import check_profile_target, inherits_chain
from quadcal.profile import load_profile
from quadcal.resources import data_root


def _run(capsys, *args: str) -> tuple[int, str, str]:
    with pytest.raises(SystemExit) as info:
        main(list(args))
    captured = capsys.readouterr()
    return info.value.code, captured.out, captured.err


@pytest.fixture
def chain(write_yaml: Callable[[str, str], Path]) -> tuple[Path, Path]:
    """parent.yaml inherits the shipped a1_rw; child.yaml inherits parent.yaml by a relative path."""
    parent = write_yaml("parent.yaml", "inherits: a1_rw\nname: parent\n")
    child = write_yaml("child.yaml", "inherits: parent.yaml\nname: child\n")
    return parent, child


def test_the_chain_is_every_file_inherited(chain: tuple[Path, Path]) -> None:
    parent, child = chain
    shipped = data_root() / "profiles"
    assert inherits_chain(load_profile(child)) == [child.resolve(), parent.resolve(),
                                                   (shipped / "a1_rw.yaml").resolve(), (shipped / "a1.yaml").resolve()]


@pytest.mark.parametrize("command", ["calibrate-com", "excite-inertia"])
@pytest.mark.parametrize("target, role", [("child", "the input profile"), ("parent", "a profile the input inherits"),
                                          ("shipped", "a profile the input inherits")])
def test_a_profile_of_the_chain_is_refused_before_the_run(capsys, tmp_path, chain, command, target, role) -> None:
    parent, child = chain
    path = {"child": child, "parent": parent, "shipped": data_root() / "profiles" / "a1.yaml"}[target]
    before = path.read_bytes()
    out = tmp_path / "run"
    code, _, err = _run(capsys, command, "--profile", str(child), "--write-profile", str(path), "--force",
                        "--out", str(out))
    assert code == 2 and err.strip() == f"quadcal: error: --write-profile {path}: refusing to overwrite {role}"
    assert path.read_bytes() == before and not out.exists()


def test_an_existing_file_needs_force(capsys, tmp_path) -> None:
    mine = tmp_path / "mine.yaml"
    mine.write_text("# something else\n")
    out = tmp_path / "run"
    code, _, err = _run(capsys, "excite-inertia", "--axis", "x", "--cycles", "4", "--write-profile", str(mine),
                        "--out", str(out))
    assert code == 2
    assert err.strip() == f"quadcal: error: --write-profile {mine}: file exists; give --force to replace it"
    assert mine.read_text() == "# something else\n" and not out.exists()
    code, _, err = _run(capsys, "excite-inertia", "--axis", "x", "--cycles", "4", "--write-profile", str(mine),
                        "--force", "--out", str(out))
    assert code == 0, err
    assert load_profile(mine).profile.name == "a1_rw_calibrated"


def test_check_profile_target_rules(tmp_path, chain) -> None:
    parent, child = chain
    source = load_profile(child)
    check_profile_target(tmp_path / "new.yaml", source, force=False)  # a new file: allowed
    (tmp_path / "old.yaml").write_text("x: 1\n")
    check_profile_target(tmp_path / "old.yaml", source, force=True)
    with pytest.raises(InputError, match="file exists"):
        check_profile_target(tmp_path / "old.yaml", source, force=False)
    with pytest.raises(InputError, match="refusing to overwrite a profile the input inherits"):
        check_profile_target(tmp_path / "sub" / ".." / "parent.yaml", source, force=True)
