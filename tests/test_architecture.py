"""The import directions of docs/architecture.md, as import-linter contracts in pyproject.toml."""

from __future__ import annotations

import ast
import pkgutil
import subprocess
import sys
import tomllib
from pathlib import Path

from importlinter.cli import lint_imports

import firmware_sim

PYPROJECT = Path(__file__).resolve().parents[1] / "pyproject.toml"
CONFIG = tomllib.loads(PYPROJECT.read_text())


def _contracts() -> list[dict]:
    return CONFIG["tool"]["importlinter"]["contracts"]


def _named(contract: dict) -> set[str]:
    """Every module a contract names: its sources, its forbidden modules, the rooms of its layers."""
    names = set(contract.get("source_modules", ())) | set(contract.get("forbidden_modules", ()))
    for layer in contract.get("layers", ()):
        names.update(name.strip() for name in layer.replace(":", "|").split("|"))
    return names


def test_every_import_contract_is_kept(capsys):
    status = lint_imports(config_filename=str(PYPROJECT), no_cache=True, no_logo=True)
    assert status == 0, capsys.readouterr().out


def test_every_installed_package_is_a_root_package_under_a_contract():
    """A new top-level package must be installed, linted and given a rule, or it escapes them all."""
    patterns = CONFIG["tool"]["setuptools"]["packages"]["find"]["include"]
    installed = {pattern.rstrip("*").rstrip(".") for pattern in patterns}
    on_disk = {init.parent.name for init in PYPROJECT.parent.glob("*/__init__.py")} - {"tests"}
    assert on_disk - installed == set()
    roots = set(CONFIG["tool"]["importlinter"]["root_packages"])
    assert installed - roots == set()
    named = set().union(*(_named(contract) for contract in _contracts()))
    assert roots - named == set()


def test_every_room_of_the_runtime_has_its_place_in_the_layers():
    """A new subpackage or top-level module of firmware_sim must be given a layer, or it escapes the rules."""
    layered = set()
    for contract in _contracts():
        if contract["type"] == "layers":
            layered |= {name for name in _named(contract) if name.startswith("firmware_sim.")}
    rooms = {f"firmware_sim.{info.name}" for info in pkgutil.iter_modules(firmware_sim.__path__)}
    assert rooms - layered == set()
    assert layered - rooms == set()  # no rule about a room that is gone


def test_every_room_says_what_it_owns_and_what_it_may_import():
    for info in pkgutil.iter_modules(firmware_sim.__path__):
        if info.ispkg:
            doc = __import__(f"firmware_sim.{info.name}", fromlist=["_"]).__doc__ or ""
            assert "May import" in doc, info.name


def test_no_test_module_imports_another():
    """What test modules share lives in a room's conftest.py or a helper module (docs/testing_our_suite.md)."""
    tests = Path(__file__).resolve().parent
    offenders = []
    for path in tests.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            names = [alias.name for alias in node.names] if isinstance(node, ast.Import) else \
                [node.module or ""] if isinstance(node, ast.ImportFrom) else []
            offenders += [f"{path.relative_to(tests)}: {name}" for name in names
                          if name.rpartition(".")[2].startswith("test_")]
    assert offenders == []


def test_the_task_table_of_the_architecture_doc_is_the_code_s():
    script = PYPROJECT.parent / "docs" / "task_table.py"
    done = subprocess.run([sys.executable, str(script), "--check"], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stdout + done.stderr
