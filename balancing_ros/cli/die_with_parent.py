"""Exec a command that the kernel sends SIGTERM when its parent process dies (Linux).

Usage: ``python -I -S die_with_parent.py PARENT_PID COMMAND [ARG ...]``. Sets
``PR_SET_PDEATHSIG`` (kept across ``execve``), checks that the parent is still ``PARENT_PID``
(it may have died before the setting took effect), then replaces itself with the command. It
imports nothing from the package so that it starts in a few milliseconds with ``-I -S``.
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys

PR_SET_PDEATHSIG = 1


def main(argv: list[str]) -> int:
    if len(argv) < 3:
        print("usage: die_with_parent.py PARENT_PID COMMAND [ARG ...]", file=sys.stderr)
        return 2
    parent, command = int(argv[1]), argv[2:]
    libc = ctypes.CDLL(None, use_errno=True)
    if libc.prctl(PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0) != 0:
        print(f"prctl(PR_SET_PDEATHSIG) failed: {os.strerror(ctypes.get_errno())}", file=sys.stderr)
        return 2
    if os.getppid() != parent:
        return 143  # the launcher died before the setting took effect: do not start
    os.execvp(command[0], command)
    return 2  # not reached: execvp raises on failure


if __name__ == "__main__":
    sys.exit(main(sys.argv))
