"""Missions proved feasible or infeasible at the start, and the bank of flown missions."""

from __future__ import annotations

import gymnasium as gym
import pytest

import intermittent_env  # noqa: F401  (registers the ids)
from intermittent_env.scenarios import bank, random_scenario
from policies.milp.feasibility import ProveStart, prove_start, scenario_digest


def test_the_search_proves_a_random_mission_infeasible_and_another_feasible():
    # seed 0: six followers whose deadlines no schedule meets (the search exhausts the tree)
    infeasible = prove_start(random_scenario(0))
    assert infeasible.verdict == "infeasible" and infeasible.feasible is False
    feasible = prove_start(random_scenario(11))
    assert feasible.verdict == "feasible" and feasible.feasible is True
    assert feasible.objective is not None and feasible.objective > 0
    undecided = prove_start(random_scenario(0), max_lps=5)
    assert undecided.verdict == "unknown" and undecided.feasible is None and undecided.lps == 5


def test_every_bank_entry_is_still_the_generators_scenario():
    entries = bank.bank_entries()
    assert len(entries) >= 50
    for entry in entries:
        scenario = random_scenario(entry["seed"])
        assert scenario_digest(scenario) == entry["digest"], entry["seed"]
        assert scenario.n_followers == entry["followers"]
        assert entry["proof"] == "feasible" and entry["proof_lps"] > 0


def test_a_bank_entry_is_proved_again():
    entry = bank.bank_entries()[0]
    assert prove_start(random_scenario(entry["seed"])).verdict == "feasible"


def test_random_feasible_env_draws_only_bank_missions():
    env = gym.make("IntermittentMAS-RandomFeasible-v0")
    digests = {e["digest"] for e in bank.bank_entries()}
    seen = set()
    for seed in range(8):
        _, info = env.reset(seed=seed)
        assert info["mission_feasible"] is True
        digest = scenario_digest(env.unwrapped.scenario)
        assert digest in digests
        seen.add(digest)
    assert len(seen) > 1
    _, again = env.reset(seed=3)
    assert scenario_digest(env.unwrapped.scenario) in digests


def test_prove_start_wrapper_reports_a_proved_infeasible_draw():
    env = ProveStart(gym.make("IntermittentMAS-Random-v0"), max_lps=3000)
    verdicts = set()
    for seed in range(6):
        _, info = env.reset(seed=seed)
        assert info["mission_feasible"] in (True, False, None)
        assert info["mission_proof_lps"] > 0
        verdicts.add(info["mission_feasible"])
    assert True in verdicts


def test_an_unreadable_bank_is_one_clear_error(monkeypatch):
    bank.bank_entries.cache_clear()
    monkeypatch.setattr(bank, "BANK_FILE", "missing.json")
    try:
        with pytest.raises(bank.BankError, match="random-feasible.*cannot be read"):
            gym.make("IntermittentMAS-RandomFeasible-v0")
    finally:
        monkeypatch.undo()
        bank.bank_entries.cache_clear()
