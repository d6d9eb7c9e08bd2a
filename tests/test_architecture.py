"""The import directions of docs/architecture.md, as import-linter contracts in pyproject.toml."""

from __future__ import annotations

import pkgutil
import subprocess
import sys
import tomllib
from pathlib import Path

from importlinter.cli import lint_imports

import firmware_sim

PYPROJECT = Path(__file__).resolve().parents[1] / "pyproject.toml"


def _contracts() -> list[dict]:
    return tomllib.loads(PYPROJECT.read_text())["tool"]["importlinter"]["contracts"]


def test_every_import_contract_is_kept(capsys):
    status = lint_imports(config_filename=str(PYPROJECT), no_cache=True, no_logo=True)
    assert status == 0, capsys.readouterr().out


def test_every_room_of_the_runtime_has_its_place_in_the_layers():
    """A new subpackage or top-level module of firmware_sim must be given a layer, or it escapes the rules."""
    layered = set()
    for contract in _contracts():
        if contract["type"] == "layers":
            for layer in contract["layers"]:
                layered.update(name.strip() for name in layer.split("|"))
    rooms = {f"firmware_sim.{info.name}" for info in pkgutil.iter_modules(firmware_sim.__path__)}
    assert rooms - layered == set()
    assert layered - rooms == set()  # no rule about a room that is gone


def test_every_room_says_what_it_owns_and_what_it_may_import():
    for info in pkgutil.iter_modules(firmware_sim.__path__):
        if info.ispkg:
            doc = __import__(f"firmware_sim.{info.name}", fromlist=["_"]).__doc__ or ""
            assert "May import" in doc, info.name


def test_the_task_table_of_the_architecture_doc_is_the_code_s():
    script = PYPROJECT.parent / "docs" / "task_table.py"
    done = subprocess.run([sys.executable, str(script), "--check"], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stdout + done.stderr
