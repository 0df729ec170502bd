"""The command line: reproduce and rollout write what the README promises."""

import json

import numpy as np

from training.cli import main


def test_reproduce_writes_summary_trajectory_and_figures(tmp_path):
    out = tmp_path / "rep"
    assert main(["reproduce", "--scenario", "paper-2", "--max-steps", "4",
                 "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    for key in ("scenario", "seed", "disturbance", "consensus_reached", "steps", "max_e1",
                "V_T", "n", "spec_satisfied_weak", "service_steps", "replan_wall_s",
                "fallback_steps"):
        assert key in summary, key
    assert summary["scenario"] == "paper-2" and summary["steps"] == 4
    assert summary["n"] == [6, 7, 7] and len(summary["max_e1"]) == 3
    assert set(summary["replan_wall_s"]) == {"median", "max", "count"}
    traj = np.load(out / "trajectory.npz")
    T = summary["steps"] + 1
    assert traj["t"].shape == (T,) and traj["leader_pos"].shape == (T, 3)
    assert traj["follower_pos"].shape == (T, 3, 3) and traj["follower_est"].shape == (T, 3, 3)
    assert traj["leader_input"].shape == (T, 4) and traj["serviced"].dtype == bool
    for name in ("a_inputs", "b_trajectories", "c_e1", "d_e2"):
        assert (out / f"{name}.png").stat().st_size > 1000


def test_rollout_and_errors(tmp_path, capsys):
    assert main(["rollout", "--policy", "random", "--out", str(tmp_path)]) == 0
    assert (tmp_path / "rollout.png").exists()
    assert main(["reproduce", "--scenario", "paper-9", "--out", str(tmp_path)]) == 2
    assert "unknown scenario" in capsys.readouterr().err


def test_evaluate_writes_tables_and_figures(tmp_path):
    out = tmp_path / "eval"
    assert main(["evaluate", "--policy", "heuristic", "--policy", "random", "--episodes", "2",
                 "--seed", "1000", "--out", str(out)]) == 0
    results = json.loads((out / "results.json").read_text())
    assert [r["policy"] for r in results["results"]] == ["heuristic", "random"]
    for r in results["results"]:
        assert 0 <= r["success_rate"] <= 1 and r["episodes"] == 2
        assert r["latency_p95_ms"] >= r["latency_median_ms"] > 0
    assert [e["seed"] for e in results["per_episode"]["random"]] == [1000, 1001]
    assert (out / "results.csv").read_text().startswith("policy,")
    assert "| heuristic |" in (out / "results.md").read_text()
    assert (out / "results.md").read_text().startswith(
        "IntermittentMAS-v0 (paper-1), 2 episodes from seed 1000")
    for name in ("metrics.png", "trajectory_heuristic.png", "trajectory_random.png"):
        assert (out / name).stat().st_size > 1000


def test_evaluate_names_the_setting_it_ran(tmp_path):
    """Random scenarios have no preset (the unused --scenario is not printed); settings
    away from their defaults are."""
    from training.evaluate import evaluate

    evaluate(["heuristic"], "IntermittentMAS-Random-v0", "paper-1", 1, 7, tmp_path,
             {"start_shift": 15.0, "disturbance_scale": 1.0}, max_steps=3)
    assert (tmp_path / "results.md").read_text().startswith(
        "IntermittentMAS-Random-v0 (start_shift 15), 1 episodes from seed 7")
    results = json.loads((tmp_path / "results.json").read_text())
    assert results["scenario"] is None and results["env"] == "IntermittentMAS-Random-v0"
    assert results["env_kwargs"] == {"start_shift": 15.0, "disturbance_scale": 1.0}


def test_evaluate_takes_the_disturbance_horizon_and_max_steps(tmp_path, capsys):
    out = tmp_path / "eval"
    assert main(["evaluate", "--policy", "milp", "--policy", "heuristic", "--episodes", "1",
                 "--disturbance", "worst-case", "--horizon", "8", "--max-steps", "3",
                 "--out", str(out)]) == 0
    results = json.loads((out / "results.json").read_text())
    assert results["env_kwargs"]["disturbance"] == "worst-case"
    assert (out / "results.md").read_text().startswith(
        "IntermittentMAS-v0 (paper-1, disturbance worst-case), 1 episodes")
    assert [e["steps"] for p in ("milp", "heuristic") for e in results["per_episode"][p]] \
        == [3, 3]
    expert = json.loads((out / "episodes" / "milp" / "seed_1000.json").read_text())
    assert expert["task"]["horizon"] == 8 and expert["task"]["max_steps"] == 3
    heuristic = json.loads((out / "episodes" / "heuristic" / "seed_1000.json").read_text())
    assert heuristic["task"]["horizon"] is None  # not the heuristic's setting
    for bad in (["--horizon", "0"], ["--horizon", "101"], ["--max-steps", "0"],
                ["--disturbance", "storm"]):
        try:
            code = main(["evaluate", *bad, "--out", str(tmp_path / "bad")])
        except SystemExit as exit:  # argparse's own type and choice errors
            code = exit.code
        assert code == 2, bad
        assert bad[0] in capsys.readouterr().err
    assert not (tmp_path / "bad").exists()
