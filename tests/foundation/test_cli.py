"""The `quadcal` command: help lists exactly the registered commands, every --help works, --version, and
importing the CLI (or asking for help) stays free of the heavy libraries."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from importlib import import_module

import click
import pytest

from quadcal import __version__
from quadcal.cli.main import COMMANDS, cli, main

HEAVY = ("mujoco", "pinocchio", "osqp")


def _main(capsys, *args):
    with pytest.raises(SystemExit) as info:
        main(list(args))
    captured = capsys.readouterr()
    return info.value.code, captured.out, captured.err


def _listed_commands(help_text):
    section = help_text.split("Commands:", 1)[1]
    return [m.group(1) for m in re.finditer(r"^\s{2}(\S+)\s", section, re.MULTILINE)]


def test_top_level_help_lists_exactly_the_commands(capsys):
    code, out, _ = _main(capsys, "--help")
    assert code == 0
    assert _listed_commands(out) == sorted(COMMANDS)
    for name, (_, one_line) in COMMANDS.items():
        assert one_line.split()[0] in out


def test_top_level_help_in_a_subprocess():
    proc = subprocess.run([sys.executable, "-m", "quadcal", "--help"], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0 and proc.stderr == ""
    assert _listed_commands(proc.stdout) == sorted(COMMANDS)


@pytest.mark.parametrize("name", sorted(COMMANDS))
def test_each_command_help(capsys, name):
    code, out, err = _main(capsys, name, "--help")
    assert code == 0, err
    assert f"Usage: quadcal {name}" in out
    command = cli.get_command(click.Context(cli), name)
    module, attr = COMMANDS[name][0].split(":")
    assert command is getattr(import_module(module), attr)
    assert command.name == name
    if isinstance(command, click.Group):  # a group's subcommands have working help too
        for sub in command.list_commands(click.Context(command)):
            code, out, err = _main(capsys, name, sub, "--help")
            assert code == 0, err
            assert f"Usage: quadcal {name} {sub}" in out


def test_experiment_commands_have_out_and_json(capsys):
    code, out, _ = _main(capsys, "drop-test", "--help")
    assert code == 0
    for option in ("--out", "--json", "--profile", "--seed", "--backend"):
        assert option in out


def test_version(capsys):
    code, out, _ = _main(capsys, "--version")
    assert code == 0
    assert out.strip() == f"quadcal, version {__version__}"
    assert re.fullmatch(r"\d+\.\d+\.\d+.*", __version__)


def test_unknown_command_is_a_usage_error(capsys):
    code, out, err = _main(capsys, "no-such-command")
    assert code == 2
    assert "Traceback" not in err and "no-such-command" in err


@pytest.mark.parametrize("argv, expected", [
    (("log", "compare", "--bogus", "a", "b"),
     "quadcal: error: quadcal log compare: No such option '--bogus'; see 'quadcal log compare --help'"),
    (("log", "video", "x.mcap", "--out", "x.mp4", "--fps", "0"),
     "quadcal: error: quadcal log video: Invalid value for '--fps': 0 is not in the range 1<=x<=120; "
     "see 'quadcal log video --help'"),
    (("log", "summarize"),
     "quadcal: error: quadcal log summarize: Missing argument 'LOG_PATH'; see 'quadcal log summarize --help'"),
])
def test_click_usage_errors_print_one_quadcal_line(capsys, argv, expected):
    code, out, err = _main(capsys, *argv)
    assert (code, out, err) == (2, "", expected + "\n")


def test_import_cli_does_not_import_heavy_libraries():
    code = ("import sys, json; import quadcal.cli.main; "
            f"print(json.dumps([m for m in {HEAVY!r} if m in sys.modules]))")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout) == []


def test_help_of_every_command_does_not_import_heavy_libraries():
    code = (
        "import sys, json\n"
        "from quadcal.cli.main import COMMANDS, main\n"
        "for name in sorted(COMMANDS):\n"
        "    try:\n"
        "        main([name, '--help'])\n"
        "    except SystemExit:\n"
        "        pass\n"
        f"sys.stderr.write(json.dumps([m for m in {HEAVY!r} if m in sys.modules]))\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0
    assert json.loads(proc.stderr) == []
