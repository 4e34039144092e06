"""Every command in the README runs on a fresh clone: the cheap ones run, the expensive ones have their config composed.

Each line of the README's ``bash`` blocks is one command. Hydra apps (train, eval, predict, bench, build) get their
config composed with the line's overrides, every value of a ``--multirun`` sweep included (an unknown key, group
option or badly typed value fails); argparse tools get their arguments parsed (``--help`` prints and exits 0); ``python
-m wild_drive list`` runs; ``make TARGET`` is checked with ``make -n``. A command of another kind fails the test, so a
new one must be taught here.
"""

from __future__ import annotations

import argparse
import importlib
import itertools
import re
import shlex
import subprocess
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir

from wild_drive.config import config_dir

README = Path(__file__).resolve().parents[1] / "README.md"
HYDRA_APPS = {
    "wild_drive.train": "train",
    "wild_drive.eval": "eval",
    "wild_drive.predict": "predict",
    "wild_drive.bench": "bench",
    "wild_drive.build": "build",
}
ARGPARSE_TOOLS = ("wild_drive", "wild_drive.tables", "wild_drive.tables.suite", "wild_drive.demo")
HYDRA_FLAGS = {"--multirun", "-m", "--resolve"}


def readme_commands() -> list[str]:
    text = README.read_text(encoding="utf-8")
    lines = []
    for block in re.findall(r"^ *```bash\n(.*?)^ *```", text, flags=re.S | re.M):
        lines += [line.strip() for line in block.splitlines() if line.strip() and not line.strip().startswith("#")]
    return lines


COMMANDS = readme_commands()


def test_the_readme_has_commands_and_stays_short():
    assert len(README.read_text(encoding="utf-8").splitlines()) <= 210
    assert any(c.startswith("python -m wild_drive.train") for c in COMMANDS) and any("--help" in c for c in COMMANDS)


def sweep(overrides: list[str]) -> list[list[str]]:
    """A multirun's ``key=a,b`` overrides expanded into every combination (values in brackets are lists, not sweeps)."""
    choices = []
    for override in overrides:
        key, sep, value = override.partition("=")
        if sep and "," in value and not value.startswith(("[", "{", "'", '"')):
            choices.append([f"{key}={v}" for v in value.split(",")])
        else:
            choices.append([override])
    return [list(combination) for combination in itertools.product(*choices)]


def compose_app(config_name: str, args: list[str]) -> None:
    if "--help" in args:
        args = [a for a in args if a != "--help"]
    overrides, skip = [], False
    for arg in args:
        if skip:
            skip = False
        elif arg == "--cfg":
            skip = True  # its value: job | hydra | all
        elif arg not in HYDRA_FLAGS:
            overrides.append(arg)
    for combination in sweep(overrides):
        with initialize_config_dir(config_dir=config_dir(), version_base="1.3"):
            cfg = compose(config_name, overrides=combination, return_hydra_config=True)
        assert cfg.task_name, combination


class Parsed(Exception):
    pass


def entry_point(module_name: str):
    """What ``python -m module_name`` calls: the module's ``main``, or its package's ``__main__.main``."""
    module = importlib.import_module(module_name)
    if getattr(module, "__path__", None) is not None:  # a package: python -m runs its __main__
        module = importlib.import_module(f"{module_name}.__main__")
    return module.main


def run_hydra_help(module_name: str, args: list[str], monkeypatch, capsys) -> None:
    """``python -m module_name ... --help`` in this process: Hydra prints the app's help and exits 0."""
    monkeypatch.setattr("sys.argv", [module_name, *args])
    with pytest.raises(SystemExit) as exit_:
        entry_point(module_name)()
    assert exit_.value.code == 0 and "Powered by Hydra" in capsys.readouterr().out


def parse_only(monkeypatch, module_name: str, args: list[str], capsys) -> argparse.Namespace | None:
    """``main(args)`` up to its argument parsing: the namespace, or None after ``--help`` (printed, exit 0)."""
    parse = argparse.ArgumentParser.parse_args

    def parse_and_stop(self, argv=None, namespace=None):
        raise Parsed(parse(self, argv, namespace))

    monkeypatch.setattr(argparse.ArgumentParser, "parse_args", parse_and_stop)
    main = entry_point(module_name)
    try:
        main(args)
    except Parsed as parsed:
        return parsed.args[0]
    except SystemExit as exit_:
        assert exit_.code == 0, f"python -m {module_name} {shlex.join(args)} exited {exit_.code}"
        assert "usage:" in capsys.readouterr().out
        return None
    raise AssertionError(f"python -m {module_name} {shlex.join(args)} did not parse its arguments")


@pytest.mark.parametrize("command", COMMANDS, ids=[c.split("#")[0].strip() for c in COMMANDS])
def test_readme_command(command, monkeypatch, capsys):
    words = shlex.split(command, comments=True)
    if words[0] == "make":
        result = subprocess.run(["make", "-n", *words[1:]], cwd=README.parent, capture_output=True, text=True)
        assert result.returncode == 0, result.stderr
        return
    assert words[:2] == ["python", "-m"], f"the README test does not know how to check {command!r}"
    module, args = words[2], words[3:]
    if module in HYDRA_APPS:
        if "--help" in args:
            run_hydra_help(module, args, monkeypatch, capsys)
        compose_app(HYDRA_APPS[module], args)
    elif module in ARGPARSE_TOOLS:
        parsed = parse_only(monkeypatch, module, args, capsys)
        if module == "wild_drive" and parsed is not None:  # cheap: run it
            monkeypatch.undo()
            from wild_drive.__main__ import main

            assert main(args) == 0
            assert "planner:" in capsys.readouterr().out
        if module == "wild_drive.demo" and parsed is not None:  # the training it would run
            compose_app("train", [f"+experiment={parsed.experiment}", *parsed.overrides])
    else:
        raise AssertionError(f"the README test does not know how to check python -m {module}")
