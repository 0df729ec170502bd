"""Every Gymnasium id, registered in one place, with its time limit and its native vector
env (``gym.make_vec(id, num_envs, vectorization_mode="vector_entry_point")``)."""

from __future__ import annotations

from gymnasium.envs.registration import register, registry

MAX_EPISODE_STEPS = 200  # samples (100 s at Ts = 0.5 s)
ENV_IDS = {
    "IntermittentMAS-v0": {"scenario": "paper-1"},
    "IntermittentMAS-Scenario2-v0": {"scenario": "paper-2"},
    "IntermittentMAS-Random-v0": {"scenario": "random"},
    "IntermittentMAS-RandomFeasible-v0": {"scenario": "random-feasible"},
}
TEAM_ENV_IDS = {  # the centralised view of several leaders (envs.team_env)
    "IntermittentMAS-TwoLeaders-v0": {"scenario": "paper-1-two-leaders"},
    "IntermittentMAS-FourLeaders-v0": {"scenario": "four-leaders-24"},
    # random team missions, a new one at each reset: K leaders, 1 to 6 K followers
    "IntermittentMAS-RandomTeams-v0": {"scenario": "random", "leaders": (2, 3, 4)},
    "IntermittentMAS-RandomTwoLeaders-v0": {"scenario": "random", "leaders": (2,)},
    "IntermittentMAS-RandomFourLeaders-v0": {"scenario": "random", "leaders": (4,)},
}


def register_envs() -> None:
    for env_id, kwargs in ENV_IDS.items():
        if env_id not in registry:
            register(id=env_id, entry_point="intermittent_env.envs.leader:IntermittentMASEnv",
                     vector_entry_point="intermittent_env.envs.vector:IntermittentMASVectorEnv",
                     max_episode_steps=MAX_EPISODE_STEPS, kwargs=kwargs)
    for env_id, kwargs in TEAM_ENV_IDS.items():
        if env_id not in registry:
            register(id=env_id, entry_point="intermittent_env.envs.team_env:IntermittentMASTeamEnv",
                     vector_entry_point="intermittent_env.envs.team_env:"
                                        "IntermittentMASTeamVectorEnv",
                     max_episode_steps=MAX_EPISODE_STEPS, kwargs=kwargs)
