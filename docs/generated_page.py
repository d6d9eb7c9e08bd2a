"""The command line of a script that writes a generated docs page: write it, or (`--check`) say
whether the page in the tree is the one the code gives, with the start of a diff when it is not."""

from __future__ import annotations

import argparse
import difflib
import sys
from pathlib import Path
from typing import Callable


def write_or_check(description: str, doc: Path, generate: Callable[[], str], source: str) -> int:
    """`source`: what the page is generated from, for the message of a stale page."""
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("--check", action="store_true", help=f"compare with {doc.name}, write nothing")
    args = parser.parse_args()
    text = generate()
    if not args.check:
        doc.write_text(text)
        print(f"wrote {doc}")
        return 0
    if doc.exists() and doc.read_text() == text:
        print(f"{doc.name} is up to date")
        return 0
    print(f"{doc.name} differs from {source}: run python docs/{Path(sys.argv[0]).name}")
    old = doc.read_text().splitlines() if doc.exists() else []
    diff = difflib.unified_diff(old, text.splitlines(), "docs/" + doc.name, "the code", lineterm="")
    print("\n".join(list(diff)[:40]))
    return 1
