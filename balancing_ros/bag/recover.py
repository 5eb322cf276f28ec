"""Recovery of runs whose recorder was killed: journals left in an output folder become bags."""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

from balancing_ros.bag.journal import SUFFIX, JournalError
from balancing_ros.bag.writer import Finalised, JournalInUse, finalise


@dataclass(frozen=True)
class Outcome:
    journal: Path
    finalised: Finalised | None = None
    error: str | None = None


def find_journals(path: Path) -> list[Path]:
    """The journals a path names: a journal, a bag name with a journal, or a folder's journals.

    Raises FileNotFoundError when the path is none of these.
    """
    sibling = path.with_name(path.name + SUFFIX)
    if path.is_file() and path.name.endswith(SUFFIX):
        return [path]
    if sibling.is_file():
        return [sibling]
    if path.is_dir():
        return sorted(p for p in path.iterdir() if p.name.endswith(SUFFIX) and p.is_file())
    raise FileNotFoundError(f"{path}: no journal, bag name or folder of that name")


def recover(path: Path) -> list[Outcome]:
    """Turn every orphaned journal under ``path`` into a bag; journals still written are skipped."""
    outcomes = []
    for journal in find_journals(path):
        try:
            outcomes.append(Outcome(journal, finalise(journal)))
        except (JournalInUse, JournalError, OSError, ValueError) as exc:
            outcomes.append(Outcome(journal, error=str(exc)))
    return outcomes


def recover_command(paths: list[Path]) -> int:
    """The ``--recover`` command: 0 when every journal became a bag, 1 on errors, 2 on bad paths."""
    code = 0
    for path in paths:
        try:
            outcomes = recover(path)
        except FileNotFoundError as exc:
            print(f"error: {exc}", file=sys.stderr)
            code = 2
            continue
        if not outcomes:
            print(f"{path}: nothing to recover")
        for outcome in outcomes:
            done = outcome.finalised
            if outcome.error:
                print(f"error: {outcome.error}", file=sys.stderr)
                code = max(code, 1)
            elif done is not None and done.path is not None:
                torn = f", {done.torn_bytes} torn bytes dropped" if done.torn_bytes else ""
                print(f"{done.path}: {done.messages} messages{torn}")
            else:
                print(f"{outcome.journal}: no messages, removed")
    return code
