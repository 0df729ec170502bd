"""The one policy registry: every spec the command line accepts, and nothing else."""

from pathlib import Path

import numpy as np
import pytest

from policies import EarliestDeadlineFirst, MILPPolicy, RandomTargets
from training.policy_registry import SPEC_HELP, make_policy, split_spec


def test_specs_split_into_name_and_model_path():
    assert split_spec("milp") == ("milp", None)
    assert split_spec("heuristic") == ("heuristic", None)
    assert split_spec("random") == ("random", None)
    assert split_spec("sac:runs/a/model.zip") == ("sac", Path("runs/a/model.zip"))


@pytest.mark.parametrize("spec", ["", "ppo", "ppo:", "dqn:x.zip", "Heuristic", "milp:x"])
def test_bad_specs_name_the_accepted_forms(spec):
    with pytest.raises(ValueError, match="must be") as err:
        split_spec(spec)
    assert SPEC_HELP in str(err.value)


def test_make_policy_builds_each_kind():
    assert isinstance(make_policy("heuristic"), EarliestDeadlineFirst)
    assert isinstance(make_policy("milp", "paper-1"), MILPPolicy)
    from policies.milp.targets import MILPTargets

    for spec, shield in (("milp-targets", False), ("milp-targets+shield", True)):
        flown = make_policy(spec, "paper-1", horizon=12)
        assert isinstance(flown, MILPTargets) and flown.action_type == "target"
        assert flown.shield == shield and flown.expert.config.horizon == 12
    a, b = make_policy("random", seed=3), make_policy("random", seed=3)
    assert isinstance(a, RandomTargets)
    obs = np.zeros(107)
    draws = [(a.predict(obs)[0], b.predict(obs)[0]) for _ in range(10)]
    assert all((x == y).all() for x, y in draws)  # the seed decides the draws
    assert len({tuple(x) for x, _ in draws}) > 1
