"""Episodes as Ray tasks: the same results as the local run, retries, failures reported by
seed, resumption; the sweep end to end; a clear error without Ray. One local Ray instance
(2 CPUs) serves the module."""

import json
import os
import sys

import gymnasium as gym
import numpy as np
import pytest

from training import faults
from training.cli import main
from training.evaluate import evaluate
from training.imitation import Demonstrations, dagger, record_demonstrations


@pytest.fixture(scope="module")
def ray_instance(tmp_path_factory):
    folder = tmp_path_factory.mktemp("faults")
    os.environ[faults.ENV] = str(folder)  # the workers inherit it at start
    os.environ["RAY_USAGE_STATS_ENABLED"] = "0"
    import ray

    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False,
             ignore_reinit_error=True)
    yield folder
    ray.shutdown()
    del os.environ[faults.ENV]


def _episodes(out):
    """Every stored episode record without its timings."""
    records = {}
    for path in sorted((out / "episodes").rglob("*.json")):
        record = json.loads(path.read_text())
        record["metrics"].pop("latency_ms")
        records[path.relative_to(out).as_posix()] = record
    return records


def test_evaluation_on_ray_equals_the_local_one(ray_instance, tmp_path):
    for ray in (None, "local"):
        evaluate(["heuristic", "random"], "IntermittentMAS-v0", "paper-1", 3, 1000,
                 tmp_path / str(ray), {"start_shift": 5.0}, ray_address=ray)
        evaluate(["milp"], "IntermittentMAS-v0", "paper-1", 1, 1000, tmp_path / f"milp{ray}",
                 ray_address=ray, max_steps=4)
    local, remote = _episodes(tmp_path / "None"), _episodes(tmp_path / "local")
    assert len(local) == 6 and local == remote
    expert_local, expert_remote = (_episodes(tmp_path / n) for n in ("milpNone", "milplocal"))
    assert len(expert_local) == 1 and expert_local == expert_remote
    assert next(iter(expert_local.values()))["metrics"]["steps"] == 4
    a, b = (json.loads((tmp_path / n / "results.json").read_text()) for n in ("None", "local"))
    assert a["per_episode"] == b["per_episode"] and a["failed"] == b["failed"] == []


def _arm(folder, key, text):
    faults.fault_file(folder, key).write_text(text)


def test_failures_are_retried_then_reported_by_seed_and_the_run_resumes(ray_instance,
                                                                        tmp_path):
    out = tmp_path / "eval"
    _arm(ray_instance, "heuristic/2001", "raise 1")  # fails once: the retry succeeds
    _arm(ray_instance, "heuristic/2002", "exit 1")   # its worker dies once: run again
    _arm(ray_instance, "heuristic/2003", "raise 2")  # fails twice: reported
    rows = evaluate(["heuristic"], "IntermittentMAS-v0", "paper-1", 4, 2000, out,
                    ray_address="local")
    results = json.loads((out / "results.json").read_text())
    assert [e["seed"] for e in results["per_episode"]["heuristic"]] == [2000, 2001, 2002]
    assert rows[0]["episodes"] == 3
    assert [(f["policy"], f["seed"]) for f in results["failed"]] == [("heuristic", 2003)]
    assert "injected failure" in results["failed"][0]["error"]
    assert "- heuristic seed 2003:" in (out / "results.md").read_text()
    done = {p.name: p.stat().st_mtime_ns for p in (out / "episodes" / "heuristic").iterdir()}
    assert sorted(done) == ["seed_2000.json", "seed_2001.json", "seed_2002.json"]
    # resume: only the missing episode runs (the fault is spent), the others are kept
    evaluate(["heuristic"], "IntermittentMAS-v0", "paper-1", 4, 2000, out, ray_address="local")
    after = {p.name: p.stat().st_mtime_ns for p in (out / "episodes" / "heuristic").iterdir()}
    assert {k: after[k] for k in done} == done and "seed_2003.json" in after
    evaluate(["heuristic"], "IntermittentMAS-v0", "paper-1", 4, 2000, tmp_path / "fresh")
    assert _episodes(out) == _episodes(tmp_path / "fresh")
    assert json.loads((out / "results.json").read_text())["failed"] == []


def test_a_local_run_retries_once_too(ray_instance, tmp_path):
    _arm(ray_instance, "random/3000", "raise 1")
    _arm(ray_instance, "random/3001", "raise 2")
    evaluate(["random"], "IntermittentMAS-v0", "paper-1", 2, 3000, tmp_path)
    results = json.loads((tmp_path / "results.json").read_text())
    assert [e["seed"] for e in results["per_episode"]["random"]] == [3000]
    assert [f["seed"] for f in results["failed"]] == [3001]


def test_demonstrations_and_dagger_labels_on_ray_equal_the_local_ones(ray_instance, tmp_path):
    from sb3_contrib import MaskablePPO

    for ray in (None, "local"):
        assert record_demonstrations("paper-1", [0], "target", tmp_path / f"d{ray}",
                                     max_steps=4, ray_address=ray) == []
    for seed in (0,):
        a, b = (np.load(tmp_path / f"d{r}" / f"episode_{seed}.npz") for r in (None, "local"))
        assert 1 <= len(a["observations"]) <= 4  # the decisions of 4 samples
        for key in ("observations", "actions", "masks"):
            assert np.array_equal(a[key], b[key])
    demos = Demonstrations(np.zeros((0, 107), np.float32), np.zeros((0, 2), np.int64),
                           np.zeros((0, 24), bool))
    labelled = []
    for ray in (None, "local"):
        env = gym.make("IntermittentMAS-v0", action_type="target", shield=True)
        model = MaskablePPO("MlpPolicy", env, seed=0, policy_kwargs={"net_arch": [16]})
        out, failures = dagger(model, "paper-1", demos, 1, [5], "target", epochs=1,
                               max_steps=4, out=tmp_path / f"dagger{ray}", ray_address=ray)
        assert failures == [] and 1 <= len(out) <= 4
        labelled.append(out)
    for key in ("observations", "actions", "masks"):
        assert np.array_equal(getattr(labelled[0], key), getattr(labelled[1], key))
    assert len(list((tmp_path / "daggerNone").glob("round_1_*/episode_7924.npz"))) == 1


def test_reproduce_all_on_ray_equals_local_and_resumes(ray_instance, tmp_path, capsys):
    for ray in ([], ["--ray"]):
        out = tmp_path / ("ray" if ray else "local")
        assert main(["reproduce", "--all", "--max-steps", "3", "--out", str(out), *ray]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert len(lines) == 4 and lines[:2] == lines[2:]
    for name in ("paper-1", "paper-2"):
        a, b = (np.load(tmp_path / r / name / "trajectory.npz") for r in ("local", "ray"))
        for key in a.files:
            assert np.array_equal(a[key], b[key]), (name, key)
    marker = tmp_path / "ray" / "episodes" / "paper-1.json"
    before = marker.stat().st_mtime_ns
    assert main(["reproduce", "--all", "--max-steps", "3", "--out", str(tmp_path / "ray"),
                 "--ray"]) == 0
    assert marker.stat().st_mtime_ns == before  # nothing ran again
    assert capsys.readouterr().out.strip().splitlines() == lines[:2]


SWEEP = """
env: IntermittentMAS-v0
timesteps: 128
seeds: [0, 1]
max_concurrent_trials: 2
vec: dummy
algos:
  ppo:
    config: {config}
    set: {{n_envs: 1, n_steps: 64, batch_size: 64, n_epochs: 1, eval_freq: 64,
           eval_episodes: 1, checkpoint_freq: 64, policy_kwargs: {{net_arch: [16]}}}}
"""


def test_a_two_trial_sweep_runs_end_to_end_and_resumes(ray_instance, tmp_path, capsys):
    config = tmp_path / "sweep.yaml"
    config.write_text(SWEEP.format(config=os.path.abspath("training/configs/ppo.yaml")))
    out = tmp_path / "sweep"
    assert main(["sweep", "--config", str(config), "--out", str(out), "--ray"]) == 0
    rows = (out / "results.csv").read_text().splitlines()
    assert rows[0].startswith("trial,algo,seed") and len(rows) == 3
    assert all(",done,128," in r for r in rows[1:]), rows
    for seed in (0, 1):
        run = out / "runs" / f"ppo-seed{seed}"
        for name in ("config.yaml", "model.zip", "evaluation.json", "eval/evaluations.npz",
                     "checkpoints/rl_model_128_steps.zip"):
            assert (run / name).exists(), name
    assert (out / "learning_curves.png").stat().st_size > 1000
    assert "| ppo-seed1 | ppo | 1 |" in (out / "results.md").read_text()
    model = out / "runs" / "ppo-seed0" / "model.zip"
    before = model.stat().st_mtime_ns
    assert main(["sweep", "--config", str(config), "--out", str(out), "--ray"]) == 0  # restore
    assert model.stat().st_mtime_ns == before and (out / "results.csv").read_text().splitlines(
    ) == rows
    config.write_text(config.read_text().replace("128", "256"))
    assert main(["sweep", "--config", str(config), "--out", str(out)]) == 2
    assert "holds a different sweep" in capsys.readouterr().err


def test_without_ray_a_one_line_usage_error(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray raises ImportError
    for argv in (["evaluate", "--episodes", "1", "--ray"], ["imitate", "--ray", "ray://x:1"],
                 ["reproduce", "--all", "--ray"], ["sweep"]):
        out = tmp_path / argv[0]
        assert main([*argv, "--out", str(out)]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "pip install 'intermittent-mas[ray]'" in err[0], err
        assert not out.exists()  # nothing written
