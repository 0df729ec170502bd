"""The ``intermittent-mas`` command line.

Every argument is checked here, before any work starts and before any output folder is
created: a bad one is a *usage error*, one line on stderr (``intermittent-mas: error:
<command>: argument --X: ...``, naming the argument, the value and the rule) and exit code
2, never a traceback.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import sys
import zipfile
from collections.abc import Callable
from importlib import resources
from pathlib import Path
from typing import NoReturn

from .policy_registry import LEARNED, SPEC_HELP, split_spec

__all__ = ["main", "build_parser", "default_config", "model_algo", "UsageError"]



class UsageError(Exception):
    """A bad command-line argument, found after parsing (``argument`` names it)."""

    def __init__(self, argument: str, message: str):
        self.argument = argument
        super().__init__(f"argument {argument}: {message}")


class _Parser(argparse.ArgumentParser):
    """``argparse`` with one-line usage errors (no usage block): ``prog: error: message``."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {' '.join(str(message).split())}\n")


def _integer(low: int, rule: str) -> Callable[[str], int]:
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be an integer {rule}, got {text!r}") from None
        if value < low:
            raise argparse.ArgumentTypeError(f"must be an integer {rule}, got {value}")
        return value
    return parse


def _number(low: float, strict: bool, rule: str) -> Callable[[str], float]:
    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be a number {rule}, got {text!r}") from None
        if not math.isfinite(value) or value < low or (strict and value == low):
            raise argparse.ArgumentTypeError(f"must be a finite number {rule}, got {text}")
        return value
    return parse


positive_int = _integer(1, ">= 1")
non_negative_int = _integer(0, ">= 0")
positive_float = _number(0.0, True, "> 0")
non_negative_float = _number(0.0, False, ">= 0")


def unit_interval(text: str) -> float:
    """A number in [0, 1]."""
    value = non_negative_float(text)
    if value > 1:
        raise argparse.ArgumentTypeError(f"must be a number in [0, 1], got {text}")
    return value


def default_config(algo: str) -> Path:
    """The shipped zoo-style config of ``algo`` (package data: works from any folder)."""
    return Path(str(resources.files("training") / "configs" / f"{algo}.yaml"))


def _check_env(env_id: str, team: bool = False) -> None:
    """``env_id`` is one of ours: a one-leader id, or with ``team`` also a team's."""
    from intermittent_env.registration import ENV_IDS, TEAM_ENV_IDS

    known = [*ENV_IDS, *TEAM_ENV_IDS] if team else list(ENV_IDS)
    if env_id.removeprefix("intermittent_env:") not in known:
        raise UsageError("--env", f"unknown env id {env_id!r}; choose from {', '.join(known)}")


def _check_out(out: str) -> None:
    path = Path(out)
    for folder in (path, *path.parents):
        if folder.exists() and not folder.is_dir():
            raise UsageError("--out", f"{out!r} must be a folder, but {str(folder)!r} is an "
                                      "existing file")


def _check_scenario(scenario: str) -> None:
    from intermittent_env.scenarios import get_scenario
    from intermittent_env.scenarios.bank import RANDOM_SOURCES

    if scenario in RANDOM_SOURCES:
        return
    try:
        get_scenario(scenario)
    except ValueError as err:  # ScenarioError: the field and the rule
        raise UsageError("--scenario", f"{str(err).splitlines()[0]}") from None


def model_algo(path: Path) -> str | None:
    """The SB3 algorithm that saved the model file at ``path`` (``ppo``, ``maskable-ppo``,
    ``sac``, ``td3``), read from its policy class in the zip's ``data`` (JSON, no code
    runs); ``None`` if unknown. Raises ``ValueError`` if the file is not an SB3 model."""
    try:
        with zipfile.ZipFile(path) as z:
            data = json.loads(z.read("data"))
        module = str(data["policy_class"]["__module__"])
    except (OSError, KeyError, TypeError, zipfile.BadZipFile, json.JSONDecodeError,
            UnicodeDecodeError):
        raise ValueError("is not a Stable-Baselines3 model file") from None
    for algo in ("sac", "td3"):
        if f".{algo}." in module:
            return algo
    if ".maskable." in module:
        return "maskable-ppo"
    return "ppo" if module.endswith("common.policies") else None


def _check_policy(spec: str) -> None:
    try:
        algo, model = split_spec(spec)
    except ValueError:
        raise UsageError("--policy", f"{spec!r}: must be {SPEC_HELP}") from None
    if model is None:
        return
    path_text = str(model)
    path = model
    if path.suffix == ".safetensors":
        from policies.policy_file import read_policy_info

        try:
            stored = read_policy_info(path).algo
        except ValueError as err:
            raise UsageError("--policy", f"{spec!r}: {err}") from None
        if stored != algo:
            raise UsageError("--policy", f"{spec!r}: {path} holds a {stored} policy, not "
                                         f"{algo}: write {stored}:{path_text}")
        return
    if not path.is_file() and path.suffix != ".zip" and Path(f"{path_text}.zip").is_file():
        path = Path(f"{path_text}.zip")
    if not path.is_file():
        raise UsageError("--policy", f"{spec!r}: no model file at {path_text}")
    try:
        saved_by = model_algo(path)
    except ValueError as err:
        raise UsageError("--policy", f"{spec!r}: {path} {err}") from None
    if saved_by is not None and saved_by != algo:
        raise UsageError("--policy", f"{spec!r}: {path} is a {saved_by.upper()} model, not "
                                     f"{algo.upper()}: write {saved_by}:{path_text}")


def _check_export(args: argparse.Namespace) -> None:
    model = Path(args.model)
    if model.suffix != ".zip" or not model.is_file():
        raise UsageError("model", f"no model zip at {args.model}")
    try:
        saved_by = model_algo(model)
    except ValueError as err:
        raise UsageError("model", f"{model} {err}") from None
    if args.algo is None:
        if saved_by is None:
            raise UsageError("--algo", f"{model}: the algorithm that saved it is unknown: "
                                       f"name it ({', '.join(LEARNED)})")
        args.algo = saved_by
    elif saved_by is not None and saved_by != args.algo:
        raise UsageError("--algo", f"{model} is a {saved_by.upper()} model, not "
                                   f"{args.algo.upper()}")
    if args.out is not None and Path(args.out).suffix != ".safetensors":
        raise UsageError("--out", f"a policy file ends in .safetensors, got {args.out!r}")


def _check(args: argparse.Namespace) -> None:
    """Every argument that needs more than its type: env ids, scenarios, models, folders."""
    if getattr(args, "env", None) is not None:
        _check_env(args.env, team=args.command in ("rollout", "evaluate", "train"))
    if args.command in ("evaluate", "imitate") or (args.command == "reproduce"
                                                   and not args.all):
        _check_scenario(args.scenario)
    if args.command in ("reproduce", "evaluate"):
        from intermittent_env.scenarios import LIMITS

        if args.horizon > LIMITS["N"]:
            raise UsageError("--horizon", f"must be at most {LIMITS['N']}, got {args.horizon}")
    if args.command == "evaluate":
        for spec in args.policy or []:
            _check_policy(spec)
        from intermittent_env.registration import TEAM_ENV_IDS

        if args.env.removeprefix("intermittent_env:") in TEAM_ENV_IDS:
            from .evaluate import _checked_team_run

            try:
                _checked_team_run(args.policy or ["heuristic"], args.env,
                                  {"start_shift": args.start_shift,
                                   "disturbance_scale": args.disturbance_scale,
                                   "target_legs": args.target_legs}, args.certified)
            except ValueError as err:
                raise UsageError("--env", str(err)) from None
    if args.command == "rollout":
        _check_policy(args.policy)
        from intermittent_env.registration import TEAM_ENV_IDS

        from .policy_registry import TEAM_POLICIES

        team = args.env.removeprefix("intermittent_env:") in TEAM_ENV_IDS
        if team and args.policy not in TEAM_POLICIES and split_spec(args.policy)[1] is None:
            raise UsageError("--policy", f"a team's env ({args.env}) takes "
                                         f"{' or '.join(TEAM_POLICIES)} or ALGO:PATH of a "
                                         f"team's run, got {args.policy!r}")
        if args.video is not None:
            from .video import check_video_path

            try:
                check_video_path(args.video)
            except ValueError as err:
                raise UsageError("--video", str(err)) from None
    if args.command == "train":
        config = Path(args.config) if args.config else default_config(args.algo)
        if not config.is_file():
            raise UsageError("--config", f"no config file at {config}")
    if args.command == "export":
        _check_export(args)
        return
    if args.command == "curves":
        if not (Path(args.run) / "curves.csv").is_file():
            raise UsageError("run", f"no curves.csv in {args.run} (train writes it)")
        if args.reference is not None and not Path(args.reference).is_file():
            raise UsageError("--reference", f"no evaluate record at {args.reference}")
        if args.reference_policy and args.reference is None:
            raise UsageError("--reference-policy", "draws a policy of --reference: give it")
        if args.bins < 1:
            raise UsageError("--bins", f"must be >= 1, got {args.bins}")
        return
    _check_out(args.out)
    if args.command == "reproduce" and args.all:
        for name in ("paper-1", "paper-2"):
            _check_out(str(Path(args.out) / name))


def _rollout(args: argparse.Namespace) -> int:
    from .rollout import rollout

    result = rollout(args.env, args.policy, args.seed, Path(args.out), args.disturbance,
                     video=None if args.video is None else Path(args.video),
                     max_steps=args.max_steps)
    print(json.dumps(result.__dict__, indent=2))
    return 0


def _reproduce(args: argparse.Namespace) -> int:
    from policies.milp import MILPConfig

    from .reproduce import reproduce, reproduce_all

    config = MILPConfig(horizon=args.horizon, planner=args.planner, real_time=args.real_time,
                        time_limit=args.time_limit, backend=args.backend,
                        initial_time_limit=args.initial_time_limit)
    if args.ray is not None and not args.all:
        raise ValueError("--ray runs the scenarios of --all as Ray tasks; add --all")
    failures = []
    if args.all:
        infos, failures = reproduce_all(["paper-1", "paper-2"], Path(args.out), args.seed,
                                        args.disturbance, config, args.max_steps, args.ray)
    else:
        infos = [reproduce(args.scenario, Path(args.out), seed=args.seed,
                           disturbance=args.disturbance, config=config,
                           max_steps=args.max_steps)]
    keys = ("scenario", "consensus_reached", "steps", "max_e1", "service_gaps_within_n",
            "spec_satisfied_weak", "replan_wall_s", "fallback_steps")
    for info in infos:
        print(json.dumps({k: info[k] for k in keys}, allow_nan=False))
    for f in failures:
        print(json.dumps({"scenario": f.key, "failed": f.error}))
    return 1 if failures else 0


def _train(args: argparse.Namespace) -> int:
    from .train import load_config, train

    config = load_config(args.config or default_config(args.algo), args.algo, args.env)
    result = train(config, args.timesteps, args.seed, Path(args.out), resume=args.resume,
                   vec=args.vec, progress_bar=not args.no_progress)
    print(json.dumps(result))
    return 0


def _evaluate(args: argparse.Namespace) -> int:
    from .evaluate import evaluate

    env_kwargs = {"start_shift": args.start_shift, "disturbance_scale": args.disturbance_scale,
                  "disturbance": args.disturbance}
    if args.target_legs != "earliest":  # the tables' settings name it only then
        env_kwargs["target_legs"] = args.target_legs
    rows = evaluate(args.policy or ["heuristic"], args.env, args.scenario, args.episodes,
                    args.seed, Path(args.out), env_kwargs, real_time=args.real_time,
                    ray_address=args.ray, max_steps=args.max_steps, horizon=args.horizon,
                    certified=args.certified)
    print((Path(args.out) / "results.md").read_text())
    return 0 if rows else 1


def _imitate(args: argparse.Namespace) -> int:
    from .imitation import imitate

    summary = imitate(args.scenario, args.action_type, args.episodes, args.seed, Path(args.out),
                      args.dagger_rounds, args.dagger_episodes, args.finetune_timesteps,
                      args.epochs, args.workers, args.max_steps, real_time=args.real_time,
                      ray_address=args.ray, dagger_beta=args.dagger_beta,
                      eval_episodes=args.eval_episodes, eval_seed=args.eval_seed)
    print(json.dumps(summary))
    return 1 if summary["failed"] else 0


def _export(args: argparse.Namespace) -> int:
    from .export import export_policy

    path = export_policy(args.model, args.algo, args.out)
    print(json.dumps({"policy_file": str(path)}))
    return 0


def _curves(args: argparse.Namespace) -> int:
    from .curves import plot_curves

    out = Path(args.out) if args.out else Path(args.run) / "curves.png"
    figure = plot_curves(args.run, out, args.reference, args.bins, args.reference_policy)
    print(json.dumps({"figure": str(figure)}))
    return 0


def _sweep(args: argparse.Namespace) -> int:
    from .sweep import sweep

    rows = sweep(args.config, Path(args.out), args.ray)
    print((Path(args.out) / "results.md").read_text())
    return 0 if all(r["status"] == "done" for r in rows) else 1


def _expert_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--real-time", action="store_true",
                   help="limit the MILP expert's solves by wall-clock time (timing studies); "
                        "by default they are limited by work, so a seed gives the same "
                        "trajectory on any machine load")


def _ray_option(p: argparse.ArgumentParser) -> None:
    p.add_argument("--ray", nargs="?", const="local", default=None, metavar="ADDRESS",
                   help="run each episode as a Ray task: alone, on a local Ray instance "
                        "(this machine's cores); with an address, on that cluster "
                        "(needs the [ray] extra)")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="intermittent-mas",
        description="Multi-agent control with intermittent communication (Xu et al.).")
    parser.add_argument("-v", "--verbose", action="store_true", help="log progress")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("rollout", help="run one episode of a leader, save a figure (and a "
                                       "video with --video)")
    p.add_argument("--env", default="IntermittentMAS-v0",
                   help="a registered Gymnasium id (a team's, such as "
                        "IntermittentMAS-TwoLeaders-v0, takes --policy milp, heuristic, random "
                        "or ALGO:PATH of a team's run)")
    p.add_argument("--policy", default="heuristic", help=SPEC_HELP)
    p.add_argument("--seed", type=non_negative_int, default=0)
    p.add_argument("--disturbance", default="uniform", choices=["uniform", "worst-case", "zero"])
    p.add_argument("--max-steps", type=positive_int, default=None,
                   help="stop after this many samples (default: the episode's end)")
    p.add_argument("--video", default=None, metavar="PATH",
                   help="also write the episode as a .gif or .mp4 (imageio)")
    p.add_argument("--out", default="out/rollout", help="folder for rollout.png/.json")
    p.set_defaults(func=_rollout)

    p = sub.add_parser("reproduce", help="run the MILP expert (Algorithm 1) on the paper's "
                                         "scenarios; write summary, trajectory, figures")
    p.add_argument("--scenario", default="paper-1",
                   help="a preset (paper-1, paper-2, paper-1-full, ...) or a YAML/JSON file")
    p.add_argument("--all", action="store_true", help="both paper scenarios, in OUT/<name>")
    p.add_argument("--disturbance", default="uniform", choices=["uniform", "worst-case", "zero"])
    p.add_argument("--seed", type=non_negative_int, default=0)
    p.add_argument("--horizon", type=positive_int, default=20,
                   help="N, samples (the paper's 20)")
    _expert_options(p)
    p.add_argument("--planner", default="search", choices=["search", "milp"],
                   help="the schedule search (default) or the generic MILP alone")
    p.add_argument("--time-limit", type=non_negative_float, default=None,
                   help="with --real-time: seconds per re-solve (default 0.9 Ts; 0: none)")
    p.add_argument("--initial-time-limit", type=positive_float, default=60.0,
                   help="with --real-time: seconds for the first solve, before the mission")
    p.add_argument("--backend", default="highspy", choices=["highspy", "cvxpy"])
    p.add_argument("--max-steps", type=positive_int, default=None,
                   help="stop after this many samples (default: the scenario's episode length)")
    p.add_argument("--out", default="out/reproduce")
    _ray_option(p)
    p.set_defaults(func=_reproduce)

    p = sub.add_parser("train", help="train a learned leader with Stable-Baselines3")
    p.add_argument("--algo", default="ppo", choices=list(LEARNED))
    p.add_argument("--env", default="IntermittentMAS-v0")
    p.add_argument("--config", default=None,
                   help="zoo-style YAML (default: the package's configs/<algo>.yaml)")
    p.add_argument("--timesteps", type=positive_int, default=200_000)
    p.add_argument("--seed", type=non_negative_int, default=0)
    p.add_argument("--out", default="runs/ppo")
    p.add_argument("--resume", action="store_true", help="continue from the last checkpoint")
    p.add_argument("--vec", default=None, choices=["native", "subproc", "dummy"],
                   help="native: one batched vector env in this process (default for ppo); "
                        "subproc: one process per env (default otherwise); dummy: single "
                        "envs in this process")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_train)

    p = sub.add_parser("evaluate", help="evaluate policies on the same held-out seeds")
    p.add_argument("--policy", action="append",
                   help=f"{SPEC_HELP} (repeat the option)")
    p.add_argument("--env", default="IntermittentMAS-v0",
                   help="a registered Gymnasium id (a team's flies its own scenario, with "
                        "--policy milp, heuristic, random or ALGO:PATH of a team's run)")
    p.add_argument("--scenario", default="paper-1")
    p.add_argument("--episodes", type=positive_int, default=50)
    p.add_argument("--seed", type=non_negative_int, default=1000)
    p.add_argument("--start-shift", type=non_negative_float, default=0.0,
                   help="perturbed starts (m)")
    p.add_argument("--disturbance-scale", type=positive_float, default=1.0)
    p.add_argument("--disturbance", default="uniform", choices=["uniform", "worst-case", "zero"])
    p.add_argument("--horizon", type=positive_int, default=20,
                   help="the expert's horizon N in samples (the paper's 20)")
    p.add_argument("--max-steps", type=positive_int, default=None,
                   help="stop each episode after this many samples (default: its end)")
    p.add_argument("--certified", action="store_true",
                   help="also run every target leader under the certified filter (the "
                        "expert's search certifies each pair, its plan is the backup)")
    p.add_argument("--target-legs", default="earliest",
                   choices=["earliest", "least-effort"],  # shield.LEG_CHOICES (a test)
                   help="the legs of shielded target leaders not trained with their own "
                        "(least-effort: the certified arrival of least L1 effort)")
    _expert_options(p)
    p.add_argument("--out", default="out/evaluate")
    _ray_option(p)
    p.set_defaults(func=_evaluate)

    p = sub.add_parser("imitate", help="clone the MILP expert (demonstrations, BC, DAgger, "
                                       "PPO fine-tuning; MaskablePPO on the shield for "
                                       "target actions)")
    p.add_argument("--scenario", default="paper-1")
    p.add_argument("--action-type", default="velocity", choices=["input", "velocity", "target"])
    p.add_argument("--episodes", type=positive_int, default=10, help="expert episodes to record")
    p.add_argument("--seed", type=non_negative_int, default=0)
    p.add_argument("--dagger-rounds", type=non_negative_int, default=0)
    p.add_argument("--dagger-episodes", type=positive_int, default=2)
    p.add_argument("--dagger-beta", type=unit_interval, default=0.0,
                   help="DAgger's mixture: in round r the expert flies each step with "
                        "probability BETA^r (default 0: the learner alone)")
    p.add_argument("--finetune-timesteps", type=non_negative_int, default=0)
    p.add_argument("--epochs", type=positive_int, default=30)
    p.add_argument("--workers", type=positive_int, default=2, help="processes recording episodes")
    p.add_argument("--eval-episodes", type=non_negative_int, default=0,
                   help="evaluate every stage, the expert and heuristic+shield on this many "
                        "held-out episodes (OUT/evaluation)")
    p.add_argument("--eval-seed", type=non_negative_int, default=1000,
                   help="the first held-out evaluation seed")
    p.add_argument("--max-steps", type=positive_int, default=None,
                   help="cap each episode (samples)")
    _expert_options(p)
    p.add_argument("--out", default="runs/imitate")
    _ray_option(p)
    p.set_defaults(func=_imitate)

    p = sub.add_parser("export", help="write a model zip's pickle-free policy file "
                                      "(safetensors: weights, normalisation, the run's facts)")
    p.add_argument("model", help="a run's model zip (config.yaml beside it)")
    p.add_argument("--algo", default=None, choices=list(LEARNED),
                   help="the algorithm that saved it (default: read from the zip)")
    p.add_argument("--out", default=None,
                   help="the policy file (default: beside the zip, .zip -> .safetensors)")
    p.set_defaults(func=_export)

    p = sub.add_parser("curves", help="plot a training run's learning curves (its "
                                      "curves.csv) against an evaluation's levels")
    p.add_argument("run", help="a training run's folder")
    p.add_argument("--reference", default=None,
                   help="an evaluate results.json: its policies' levels as lines")
    p.add_argument("--reference-policy", action="append", default=None, metavar="POLICY",
                   help="draw only this policy of --reference (repeatable; default: all)")
    p.add_argument("--bins", type=int, default=25, help="spans of env-steps averaged")
    p.add_argument("--out", default=None, help="the figure (default: RUN/curves.png)")
    p.set_defaults(func=_curves)

    p = sub.add_parser("sweep", help="Ray Tune over training runs (algorithms, seeds, "
                                     "hyperparameters from a YAML file); resumable")
    p.add_argument("--config", default="training/configs/sweep.yaml")
    p.add_argument("--out", default="runs/sweep")
    _ray_option(p)
    p.set_defaults(func=_sweep)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING,
                        format="%(levelname)s %(name)s: %(message)s")
    try:
        _check(args)
    except UsageError as err:  # as the sub-command's parser reports a bad type
        print(f"{parser.prog} {args.command}: error: {' '.join(str(err).split())}",
              file=sys.stderr)
        return 2
    try:
        return int(args.func(args))
    except (ValueError, KeyError) as err:  # a value the checks above could not see
        first = str(err).splitlines()[0] if str(err) else type(err).__name__
        print(f"intermittent-mas {args.command}: error: {first}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
