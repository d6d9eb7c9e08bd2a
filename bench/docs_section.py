"""A benchmark's printed tables, written into its section of a docs page (`--docs`).

A page holds a script's section between `<!-- bench: NAME begin -->` and `<!-- bench: NAME end -->`
(NAME the script's file name without .py, or NAME.PART for one of several sections); the script,
run with `--docs`, prints as ever and replaces what is between the markers with what it printed,
stamped with the date and the command. Everything outside the markers (the prose about the
figures) stays as written. tests/test_docs.py checks that every marker pair names a script that
can write it.
"""

from __future__ import annotations

import contextlib
import datetime
import io
import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parents[1] / "docs"


def markers(name: str) -> tuple[str, str]:
    return f"<!-- bench: {name} begin -->", f"<!-- bench: {name} end -->"


def replace_section(text: str, name: str, body: str) -> str:
    """`text` with the section `name` holding `body`; ValueError if the page has no such section."""
    begin, end = markers(name)
    if text.count(begin) != 1 or text.count(end) != 1 or text.index(begin) > text.index(end):
        raise ValueError(f"the page has no single section {begin} ... {end}")
    head, rest = text.split(begin)
    _, tail = rest.split(end)
    return f"{head}{begin}\n{body.strip()}\n{end}{tail}"


def write_section(page: str, name: str, body: str) -> None:
    path = DOCS / page
    stamp = (f"*Written by `python bench/{name.split('.')[0]}.py {' '.join(sys.argv[1:])}` on "
             f"{datetime.date.today().isoformat()}.*")
    path.write_text(replace_section(path.read_text(), name, f"{stamp}\n\n{body}"))
    print(f"[wrote section {name} of docs/{page}]")


class _Tee(io.TextIOBase):
    def __init__(self, *streams):
        self._streams = streams

    def write(self, text: str) -> int:
        for stream in self._streams:
            stream.write(text)
        return len(text)

    def flush(self) -> None:
        for stream in self._streams:
            stream.flush()


@contextlib.contextmanager
def printed():
    """What is printed inside the block, still shown as it comes: `with printed() as out: ...; out.getvalue()`."""
    captured = io.StringIO()
    with contextlib.redirect_stdout(_Tee(sys.stdout, captured)):
        yield captured
