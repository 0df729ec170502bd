"""Git worktrees of reference commits, for the benchmarks that run today's code beside
this tree in the same run (``bench_milp``, ``bench_shield``)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent


def worktree(commit: str, where: str | Path) -> Path:
    """A detached git worktree of ``commit`` under ``where`` (relative: to the current
    folder), made once and reused."""
    sha = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", commit], check=True,
                         capture_output=True, text=True).stdout.strip()
    path = Path(where).resolve() / f"reference-{sha}"
    if not path.exists():
        path.parent.mkdir(parents=True, exist_ok=True)
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(path), sha],
                       check=True, capture_output=True)
    if not (path / "intermittent_env").is_dir():
        raise SystemExit(f"{path} is not a worktree of this project: remove it")
    return path


def run_in_tree(tree: Path, script: str | Path, *args: str) -> Any:
    """Run ``script args`` in a fresh process with ``tree``'s packages first on the path,
    and return the JSON of its last line of output."""
    env = {**os.environ, "PYTHONPATH": str(tree)}
    out = subprocess.run([sys.executable, str(script), *args], check=True,
                         capture_output=True, text=True, env=env)
    return json.loads(out.stdout.strip().splitlines()[-1])
