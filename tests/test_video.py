"""Episodes you can watch: ``write_video``, ``rollout --video`` and Gymnasium's
``RecordVideo`` on our envs."""

from __future__ import annotations

import gymnasium as gym
import imageio.v3 as iio
import numpy as np
import pytest
from gymnasium.wrappers import RecordVideo

import intermittent_env  # noqa: F401
from policies import EarliestDeadlineFirst
from training.cli import main
from training.video import write_video


def _frames(n: int = 4) -> list[np.ndarray]:
    env = gym.make("IntermittentMAS-v0", action_type="target", render_mode="rgb_array")
    obs, _ = env.reset(seed=0)
    frames = [env.render()]
    leader = EarliestDeadlineFirst()
    for _ in range(n - 1):
        obs, *_ = env.step(leader.predict(obs)[0])
        frames.append(env.render())
    env.close()
    return frames


def test_gif_and_mp4_hold_every_frame(tmp_path) -> None:
    frames = _frames()
    assert frames[0].shape == (480, 480, 3) and frames[0].dtype == np.uint8
    assert not np.array_equal(frames[0], frames[-1])  # the leader moved
    gif = iio.imread(write_video(frames, tmp_path / "e.gif"), index=None)
    assert gif.shape[:3] == (4, 480, 480)
    # a palette of 256 colours: close to the frames, each frame its own
    for got, want in zip(gif[..., :3], frames, strict=True):
        assert np.abs(got.astype(int) - want).mean() < 3.0
    mp4 = iio.imread(write_video(frames, tmp_path / "e.mp4", fps=4), index=None,
                     plugin="FFMPEG")
    assert mp4.shape[:3] == (4, 480, 480)
    small = iio.imread(write_video(frames, tmp_path / "s.gif", scale=2), index=None)
    assert small.shape[1:3] == (240, 240)


@pytest.mark.parametrize("bad, message", [
    (dict(path="e.avi"), "suffix must be one of .gif, .mp4"),
    (dict(frames=[]), "no frames"),
    (dict(scale=0), "scale must be an integer >= 1"),
    (dict(fps=float("nan")), "fps must be a positive number"),
])
def test_bad_video_arguments_are_named(tmp_path, bad, message) -> None:
    args = dict(frames=_frames(1), path="e.gif", fps=4.0, scale=1) | bad
    with pytest.raises(ValueError, match=message):
        write_video(args["frames"], tmp_path / args["path"], fps=args["fps"],
                    scale=args["scale"])
    assert not list(tmp_path.iterdir())  # nothing half-written


def test_rollout_video_writes_one_frame_per_sample(tmp_path, capsys) -> None:
    video = tmp_path / "v" / "episode.gif"
    assert main(["rollout", "--policy", "heuristic+shield", "--max-steps", "5", "--video",
                 str(video), "--out", str(tmp_path / "out")]) == 0
    assert iio.imread(video, index=None).shape[0] == 6  # the reset and 5 steps
    assert (tmp_path / "out" / "rollout.png").is_file()
    assert main(["rollout", "--video", str(tmp_path / "x.avi"), "--out",
                 str(tmp_path / "o2")]) == 2
    assert "--video" in capsys.readouterr().err
    assert not (tmp_path / "o2").exists()  # checked before any work
    assert main(["rollout", "--policy", "nope", "--out", str(tmp_path / "o3")]) == 2


def test_record_video_wrapper_records_an_episode(tmp_path) -> None:
    env = gym.make("IntermittentMAS-v0", action_type="target", render_mode="rgb_array",
                   max_episode_steps=6)
    env = RecordVideo(env, str(tmp_path / "videos"), episode_trigger=lambda k: True,
                      disable_logger=True)
    env.reset(seed=0)
    env.action_space.seed(0)
    done = False
    while not done:
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        done = terminated or truncated
    env.close()
    files = list((tmp_path / "videos").glob("*.mp4"))
    assert len(files) == 1
    frames = iio.imread(files[0], index=None, plugin="FFMPEG")
    assert frames.shape[0] == 7 and frames.shape[1:3] == (480, 480)
