"""The docs that are written from the code are current, and the ones that point at code point at something.

Each generated page has its script's `--check` run here (as tests/test_architecture.py runs
docs/task_table.py's): a parameter, option or default changed without regenerating fails the suite.
"""

from __future__ import annotations

import ast
import importlib.util
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
NODE_ID = re.compile(r"`(tests/[\w/]+\.py(?:::\w+)+)`")


@pytest.mark.parametrize("script", ["param_reference.py", "cli_reference.py"])
def test_the_generated_reference_is_the_code_s(script):
    done = subprocess.run([sys.executable, str(DOCS / script), "--check"], capture_output=True, text=True,
                          timeout=120, cwd=ROOT)
    assert done.returncode == 0, done.stdout + done.stderr


def _conformance_rows() -> list[list[str]]:
    text = (DOCS / "mavlink.md").read_text()
    section = text[text.index("## Conformance"):]
    rows = [line for line in section.splitlines() if line.startswith("| ")]
    header, body = rows[0], rows[1:]
    assert header.rstrip(" |").endswith("checked by"), header
    return [[cell.strip() for cell in row.strip().strip("|").split(" | ")] for row in body]


def _defined(path: Path) -> set[str]:
    """"name" for each test function and "Class::name" for each method of the file."""
    names = set()
    for node in ast.parse(path.read_text()).body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            names.add(node.name)
        elif isinstance(node, ast.ClassDef):
            names.update(f"{node.name}::{item.name}" for item in node.body
                         if isinstance(item, (ast.FunctionDef, ast.AsyncFunctionDef)))
    return names


def test_every_conformance_row_names_tests_and_every_test_it_names_exists():
    rows = _conformance_rows()
    assert len(rows) > 10
    missing = []
    for row in rows:
        area, checked_by = row[0], row[-1]
        named = NODE_ID.findall(checked_by)
        if area == "Not yet":
            assert not named
            continue
        assert named, f"the row {area!r} names no test"
        for node_id in named:
            path, name = node_id.split("::", 1)
            if not (ROOT / path).is_file() or name not in _defined(ROOT / path):
                missing.append(f"{area}: {node_id}")
    assert missing == []


def test_every_docs_page_is_in_the_index():
    index = (DOCS / "index.md").read_text()
    linked = set(re.findall(r"\]\(([\w.-]+\.md)(?:#[\w-]*)?\)", index))
    pages = {path.name for path in DOCS.glob("*.md")} - {"index.md"}
    assert pages - linked == set()


def _bench_sections() -> list[tuple[str, str]]:
    """(page, section name) of every `<!-- bench: NAME begin -->` in the docs."""
    return [(page.name, name) for page in sorted(DOCS.glob("*.md"))
            for name in re.findall(r"<!-- bench: ([\w.]+) begin -->", page.read_text())]


def _docs_section():
    spec = importlib.util.spec_from_file_location("docs_section", ROOT / "bench" / "docs_section.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_every_bench_section_of_the_docs_has_its_end_and_a_script_that_writes_it():
    sections = _bench_sections()
    assert {name.split(".")[0] for _, name in sections} >= {"bench_paper", "bench_rotor_loss",
                                                              "bench_campaign_studies"}
    module = _docs_section()
    for page, name in sections:
        module.replace_section((DOCS / page).read_text(), name, "x")  # one begin, one end, in order
        script = (ROOT / "bench" / f"{name.split('.')[0]}.py").read_text()
        assert '"--docs"' in script and f'write_section("{page}"' in script, (page, name)


def test_a_section_is_replaced_between_its_markers_only_and_a_page_without_it_is_refused():
    module = _docs_section()
    page = "intro\n<!-- bench: b begin -->\nold table\n<!-- bench: b end -->\nprose after\n"
    assert module.replace_section(page, "b", "new table\n") == \
        "intro\n<!-- bench: b begin -->\nnew table\n<!-- bench: b end -->\nprose after\n"
    for broken in ("no markers", "<!-- bench: b end -->\n<!-- bench: b begin -->", page + page):
        with pytest.raises(ValueError):
            module.replace_section(broken, "b", "new")


def test_the_readme_keeps_the_set_up_command_ci_runs():
    ci_command = (ROOT / ".ci" / "run").read_text().strip().splitlines()[-1]
    readme = (ROOT / "README.md").read_text().splitlines()
    assert f"    {ci_command}" in readme
    assert "    python3 -m venv .venv && .venv/bin/pip install -e '.[plot,fast]' && .venv/bin/slidequad-sitl" in readme
