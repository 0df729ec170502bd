"""`reproduce` as a user pipes it: clean stdout, strict JSON, files that can be re-checked, and
bit-identical trajectories whatever the machine's load (work limits, not wall-clock)."""

import json
import subprocess
import sys

import numpy as np

HOG = "import time\nt = time.time()\nwhile time.time() - t < 120: pass"


def _reproduce(out, *extra):
    cmd = [sys.executable, "-m", "training.cli", "reproduce", "--scenario", "paper-1",
           "--max-steps", "14", "--out", str(out), *extra]
    return subprocess.run(cmd, capture_output=True, text=True, check=True, timeout=600)


def _strict(text):
    def no_constant(name):
        raise ValueError(f"non-standard JSON constant {name}")
    return json.loads(text, parse_constant=no_constant)


def test_stdout_is_json_and_the_files_recheck(tmp_path):
    done = _reproduce(tmp_path / "a")
    lines = done.stdout.strip().splitlines()
    assert len(lines) == 1, done.stdout  # nothing from the solver on stdout
    line = _strict(lines[0])
    summary = _strict((tmp_path / "a" / "summary.json").read_text())
    assert line["steps"] == summary["steps"] == 14
    assert summary["horizon"] == 20 and summary["planner"] == "search"
    assert summary["real_time"] is False and summary["time_limit_s"] is None
    traj = np.load(tmp_path / "a" / "trajectory.npz")
    pre, post, true = traj["follower_est_pre"], traj["follower_est"], traj["follower_pos"]
    assert pre.shape == post.shape == true.shape
    # max ||e1|| from the file: its peaks come just before the resets
    e1 = np.maximum(np.linalg.norm(true - pre, axis=2), np.linalg.norm(true - post, axis=2))
    np.testing.assert_allclose(e1.max(axis=0), summary["max_e1"], rtol=1e-12)
    assert (np.linalg.norm(true - pre, axis=2).max(axis=0)
            > np.linalg.norm(true - post, axis=2).max(axis=0)).all()


def test_same_seed_same_trajectory_under_load(tmp_path):
    _reproduce(tmp_path / "quiet")
    hogs = [subprocess.Popen([sys.executable, "-c", HOG]) for _ in range(2)]
    try:
        _reproduce(tmp_path / "loaded")
    finally:
        for h in hogs:
            h.kill()
            h.wait()
    a, b = (np.load(tmp_path / name / "trajectory.npz") for name in ("quiet", "loaded"))
    assert a.files == b.files
    for key in a.files:
        assert np.array_equal(a[key], b[key]), key
    sa, sb = (_strict((tmp_path / n / "summary.json").read_text()) for n in ("quiet", "loaded"))
    assert sa["service_steps"] == sb["service_steps"] and sa["l1_effort"] == sb["l1_effort"]
