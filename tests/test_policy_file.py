"""Pickle-free policy files (safetensors): the shipped models act as their zips do, load
without SB3, and a corrupt, mismatched or incomplete model ends in one clear error."""

import dataclasses
import shutil
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from intermittent_env.envs.observations import LEADER_OBS_VERSION
from policies.policy_file import (
    PolicyFileError,
    PolicyInfo,
    read_policy_file,
    read_policy_info,
    write_policy_file,
)
from training.cli import main
from training.export import export_policy, load_zip_policy
from training.policy_registry import make_policy

MODELS = Path(__file__).resolve().parents[1] / "docs" / "models"
# folder -> (algorithm, the zips shipped beside their policy files)
SHIPPED = {
    "maskable-ppo-random": ("maskable-ppo", ("model",)),
    "ppo-random": ("ppo", ("model",)),
    "maskable-ppo-lagrangian-random": ("maskable-ppo", ("model",)),
    "ppo-velocity-dagger": ("ppo", ("model", "model_bc", "model_dagger")),
    "maskable-ppo-target-dagger": ("maskable-ppo", ("model", "model_bc", "model_dagger")),
}


def _observations(action_type: str, n: int = 300) -> np.ndarray:
    """States of short episodes under random actions, and uniform draws over a wide box."""
    env = gym.make("IntermittentMAS-Random-v0", action_type=action_type, max_episode_steps=30)
    env.action_space.seed(0)
    obs, _ = env.reset(seed=0)
    states, seed = [], 0
    while len(states) < n // 2:
        states.append(obs)
        obs, _, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated or truncated:
            seed += 1
            obs, _ = env.reset(seed=seed)
    env.close()
    wide = np.random.default_rng(1).uniform(-5, 5, (n - len(states), obs.size))
    return np.concatenate([np.array(states), wide]).astype(np.float32)


@pytest.mark.parametrize("folder", sorted(SHIPPED))
def test_a_shipped_policy_file_acts_as_its_zip(folder):
    algo, names = SHIPPED[folder]
    for name in names:
        zipped, facts = load_zip_policy(MODELS / folder / f"{name}.zip", algo)
        fast, info = read_policy_file(MODELS / folder / f"{name}.safetensors")
        assert info == facts.info and fast.action_type == info.action_type
        assert fast.model is None and info.observation_layout == LEADER_OBS_VERSION
        obs = _observations(info.action_type)
        np.testing.assert_array_equal(fast.predict(obs)[0], zipped.predict(obs)[0])
        if info.action_type == "target":  # with masks, one row at a time too
            masks = np.random.default_rng(2).random((len(obs), 24)) < 0.5
            masks[:, [0, 12]] = True
            got = [fast.predict(o, action_masks=m)[0] for o, m in zip(obs, masks, strict=True)]
            want = [zipped.predict(o, action_masks=m)[0]
                    for o, m in zip(obs, masks, strict=True)]
            np.testing.assert_array_equal(got, want)


def test_the_shipped_policy_files_are_the_export_of_their_zips(tmp_path):
    """Exporting a shipped zip again gives the shipped file's tensors and metadata (a
    stale file fails here; safetensors writes the metadata in no fixed order)."""
    from safetensors import safe_open

    def content(path: Path):
        with safe_open(str(path), framework="numpy") as f:
            return f.metadata(), {k: f.get_tensor(k) for k in f.keys()}  # noqa: SIM118

    for folder, (algo, names) in SHIPPED.items():
        for name in names:
            again = export_policy(MODELS / folder / f"{name}.zip", algo,
                                  tmp_path / f"{folder}-{name}.safetensors")
            shipped = MODELS / folder / f"{name}.safetensors"
            (meta, tensors), (meta2, tensors2) = content(again), content(shipped)
            assert meta == meta2 and tensors.keys() == tensors2.keys(), shipped
            for key, t in tensors.items():
                np.testing.assert_array_equal(t, tensors2[key])


def test_a_policy_file_loads_and_acts_without_stable_baselines3():
    path = MODELS / "maskable-ppo-random" / "model.safetensors"
    code = (
        "import sys; sys.modules['stable_baselines3'] = None; sys.modules['sb3_contrib'] = None\n"
        "import numpy as np\n"
        "from training.policy_registry import make_policy\n"
        f"p = make_policy('maskable-ppo:{path}')\n"
        "a, _ = p.predict(np.zeros(p.fast.obs_shape, np.float32))\n"
        "assert p.model is None and p.action_type == 'target' and p.shield\n"
        "print(a.tolist())\n")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=300)
    assert run.returncode == 0, run.stderr
    zipped, _ = load_zip_policy(MODELS / "maskable-ppo-random" / "model.zip", "maskable-ppo")
    assert eval(run.stdout) == zipped.predict(np.zeros(zipped.obs_shape, np.float32))[0].tolist()


@pytest.fixture(scope="module")
def small():
    """The smallest shipped policy, loaded from its zip."""
    return load_zip_policy(MODELS / "ppo-velocity-dagger" / "model.zip", "ppo")


def _rewrite(path: Path, edit) -> Path:
    data = bytearray(path.read_bytes())
    edit(data)
    path.write_bytes(bytes(data))
    return path


def test_a_corrupt_or_foreign_policy_file_is_one_clear_error(small, tmp_path):
    fast, facts = small
    good = write_policy_file(fast, tmp_path / "good.safetensors", facts.info)
    assert read_policy_info(good) == facts.info
    cases = {
        "a changed value": (lambda d: d.__setitem__(len(d) - 3, d[len(d) - 3] ^ 0xFF),
                            "do not match their digest"),
        "cut short": (lambda d: d.__delitem__(slice(len(d) - 100, None)),
                      "not a readable safetensors file"),
        "garbage": (lambda d: d.__setitem__(slice(0, 8), b"\xff" * 8),
                    "not a readable safetensors file"),
    }
    for label, (edit, words) in cases.items():
        bad = tmp_path / f"{label}.safetensors"
        shutil.copy(good, bad)
        _rewrite(bad, edit)
        with pytest.raises(PolicyFileError, match=words) as err:
            read_policy_file(bad)
        assert str(bad) in str(err.value) and "\n" not in str(err.value), label
    with pytest.raises(PolicyFileError, match="no such policy file"):
        read_policy_file(tmp_path / "missing.safetensors")
    older = write_policy_file(fast, tmp_path / "v0.safetensors",
                              PolicyInfo("ppo", "velocity", False, "IntermittentMAS-v0", 0))
    with pytest.raises(PolicyFileError, match=f"observation layout version 0, but this "
                                              f"code's leader observation is version "
                                              f"{LEADER_OBS_VERSION}"):
        read_policy_file(older)
    from safetensors.numpy import save_file

    info = dataclasses.replace(facts.info, target_legs="least-effort", shield_depth=1)
    slower = write_policy_file(fast, tmp_path / "slower.safetensors", info)
    assert read_policy_info(slower) == info  # the legs and the look-ahead it trained with
    assert read_policy_info(good).shield_depth == 2  # not stored: the default
    _rewrite(slower, lambda d: d.__setitem__(d.index(b"least-effort"), ord("L")))
    with pytest.raises(PolicyFileError, match="target_legs 'Least-effort' is not one of"):
        read_policy_file(slower)
    deeper = write_policy_file(fast, tmp_path / "deeper.safetensors", info)
    _rewrite(deeper, lambda d: d.__setitem__(d.index(b'"shield_depth":"1"') + 16, ord("0")))
    with pytest.raises(PolicyFileError, match="shield_depth '0' is not a number of legs"):
        read_policy_file(deeper)
    other = tmp_path / "other.safetensors"
    save_file({"w": np.ones(3)}, str(other), metadata={"format": "something-else"})
    with pytest.raises(PolicyFileError, match="not an intermittent-mas policy file"):
        read_policy_file(other)


def test_the_command_line_reads_policy_files_and_rejects_bad_ones(small, tmp_path, capsys):
    fast, facts = small
    good = write_policy_file(fast, tmp_path / "good.safetensors", facts.info)
    policy = make_policy(f"ppo:{good}")
    assert policy.action_type == "velocity" and not policy.shield

    def error(argv) -> str:
        code = main(argv)
        err = capsys.readouterr().err.strip()
        assert code == 2 and len(err.splitlines()) == 1 and "Traceback" not in err, err
        return err

    out = tmp_path / "eval"
    line = error(["evaluate", "--policy", f"maskable-ppo:{good}", "--out", str(out)])
    assert f"holds a ppo policy, not maskable-ppo: write ppo:{good}" in line
    bad = shutil.copy(good, tmp_path / "bad.safetensors")
    _rewrite(bad, lambda d: d.__setitem__(len(d) - 1, d[-1] ^ 1))
    assert "the file is corrupt" in error(["evaluate", "--policy", f"ppo:{bad}", "--out",
                                           str(out)])
    assert not out.exists()
    line = error(["export", str(tmp_path / "nope.zip")])
    assert "no model zip at" in line


def _folder(tmp_path: Path, drop: str = "", corrupt: str = "") -> Path:
    """A copy of a shipped normalised run folder, one file dropped or garbled."""
    folder = tmp_path / f"run-{drop}{corrupt}"
    folder.mkdir()
    for name in ("model.zip", "config.yaml", "vecnormalize.pkl"):
        if name != drop:
            shutil.copy(MODELS / "ppo-random" / name, folder / name)
    if corrupt:
        (folder / corrupt).write_bytes(b"\x80\x04garbage")
    return folder / "model.zip"


@pytest.mark.parametrize(("drop", "corrupt", "words"), [
    ("config.yaml", "", "no config.yaml beside it"),
    ("vecnormalize.pkl", "", "observations were normalised, but vecnormalize.pkl is missing"),
    ("", "vecnormalize.pkl", "vecnormalize.pkl: not a readable pickle"),
    ("", "config.yaml", "config.yaml: not readable YAML"),
])
def test_a_model_folder_missing_or_garbling_a_file_is_one_clear_error(tmp_path, capsys, drop,
                                                                      corrupt, words):
    model = _folder(tmp_path, drop, corrupt)
    with pytest.raises(ValueError, match=words):
        make_policy(f"ppo:{model}")
    out = tmp_path / "eval"
    code = main(["evaluate", "--policy", f"ppo:{model}", "--episodes", "1", "--out", str(out)])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and words in err, err
    assert not out.exists()  # nothing half-written


def test_evaluate_flies_a_leader_with_the_legs_and_look_ahead_it_trained_with(tmp_path,
                                                                               monkeypatch):
    """A policy file's ``target_legs`` and ``shield_depth`` reach the env ``evaluate``
    makes for it (and a baseline gets the run's legs only with its shield)."""
    import training.evaluate as evaluation
    from training.evaluate import EpisodeTask, evaluate_episode

    fast, facts = load_zip_policy(MODELS / "maskable-ppo-random" / "model.zip", "maskable-ppo")
    info = dataclasses.replace(facts.info, target_legs="least-effort", shield_depth=1)
    path = write_policy_file(fast, tmp_path / "slow.safetensors", info)
    made: list[dict] = []
    real_make = evaluation.gym.make
    monkeypatch.setattr(evaluation.gym, "make",
                        lambda env_id, **kw: made.append(kw) or real_make(env_id, **kw))
    legs = (("target_legs", "earliest"),)
    for policy in (f"maskable-ppo:{path}", "heuristic"):
        evaluate_episode(EpisodeTask(policy, "IntermittentMAS-v0", "paper-1", legs, 1000,
                                     max_steps=2))
    learned, baseline = made
    assert (learned["target_legs"], learned["shield_depth"]) == ("least-effort", 1)
    assert "target_legs" not in baseline and "shield_depth" not in baseline
    unwrapped = real_make("IntermittentMAS-v0", **learned).unwrapped
    assert (unwrapped.mission.shield.leg_choice, unwrapped.mission.shield.depth) == (
        "least-effort", 1)
