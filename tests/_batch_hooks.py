"""Test-only field stages for tests/test_batch.py: one that hangs, one that crashes its process.

tests/test_batch.py registers this module through the entry point of a temporary distribution
(a ``.dist-info`` folder it writes and puts on ``PYTHONPATH``), the way a studio's plugin is
found; it is never installed, and nothing in skelframe knows of it.
"""
from __future__ import annotations

import os
import signal
import time
from pathlib import Path

from skelframe import hookimpl
from skelframe.stages import FieldSolver


class HangField(FieldSolver):
    """Never returns, and ignores SIGTERM (test only)."""

    name = "test-hang"

    def __init__(self, pidfile: str = ""):
        self.pidfile = pidfile

    def run(self, mesh, endpoints):
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        if self.pidfile:
            Path(self.pidfile).write_text(str(os.getpid()))
        while True:
            time.sleep(60)


class CrashField(FieldSolver):
    """Kills its own process with SIGSEGV, as a crash in compiled code would (test only)."""

    name = "test-crash"

    def run(self, mesh, endpoints):
        os.kill(os.getpid(), signal.SIGSEGV)


@hookimpl
def register_field_solvers(register):
    register(HangField)
    register(CrashField)
