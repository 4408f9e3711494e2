"""What a report says about where it was made: git commit, machine, planner options."""

from __future__ import annotations

import os
import platform
import subprocess
from dataclasses import asdict
from pathlib import Path

from ftplan.solver.study import StudyOptions


def git_commit(cwd: Path | None = None) -> str:
    """HEAD of the checkout holding this file (or ``cwd``), marked when tracked files have changes."""
    cwd = Path(cwd or Path(__file__).resolve().parents[2])
    try:
        h = subprocess.run(["git", "rev-parse", "HEAD"], cwd=cwd, capture_output=True, text=True, timeout=10)
        if h.returncode != 0:
            return "unknown (not a git checkout)"
        d = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=cwd, capture_output=True, text=True, timeout=10)
        return h.stdout.strip() + (" (with uncommitted changes)" if d.stdout.strip() else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def machine() -> str:
    """CPU model, logical cores, Python and OS of this machine."""
    cpu = platform.processor() or "unknown CPU"
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            for line in fh:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return f"{cpu}, {os.cpu_count()} logical cores, Python {platform.python_version()}, {platform.system()} {platform.release()}"


def options_text(options: StudyOptions) -> str:
    """``name=value, ...`` of a study's planner options."""
    return ", ".join(f"{k}={v}" for k, v in asdict(options).items())
