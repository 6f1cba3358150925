"""The command line: ``sb3-cv-rl train | evaluate | record | list-envs`` (``train.py`` is ``train``).

Every mistake a user can make ends in one line on stderr and exit status 2.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path

from sb3_cv_rl.errors import UsageError

EXIT_USAGE = 2


class _Parser(argparse.ArgumentParser):
    """argparse, with its errors on one line (and exit status 2)."""

    def error(self, message: str) -> None:  # type: ignore[override]
        raise UsageError(f"{message} (see `{self.prog} --help`)")


def _int_at_least(minimum: int):
    """An argparse type: an integer >= ``minimum``."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            value = None
        if value is None or value < minimum:
            raise argparse.ArgumentTypeError(f"expected an integer >= {minimum}, got {text!r}")
        return value

    return parse


_positive_int = _int_at_least(1)
_non_negative_int = _int_at_least(0)


def _probability(text: str) -> float:
    """An argparse type: a number in [0, 1]."""
    try:
        value = float(text)
    except ValueError:
        value = None
    if value is None or not 0.0 <= value <= 1.0:
        raise argparse.ArgumentTypeError(f"expected a probability between 0 and 1, got {text!r}")
    return value


def _timesteps(text: str) -> int:
    """Positive integer; ``50k``, ``1e5`` and ``1_000_000`` are accepted too."""
    cleaned = text.strip().lower().replace("_", "")
    scale = {"k": 1_000, "m": 1_000_000}.get(cleaned[-1:], 1)
    number = cleaned[:-1] if scale != 1 else cleaned
    try:
        value = float(number) * scale
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected a positive number of steps such as 50000 or 50k, got {text!r}") from None
    if value < 1 or value != int(value):
        raise argparse.ArgumentTypeError(f"expected a positive whole number of steps, got {text!r}")
    return int(value)


def add_train_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--env", metavar="ID",
                        help="environment id, e.g. sb3_cv_rl/FrozenLake-v0, FrozenLake-v1, CartPole-v1 "
                             "(required unless --resume)")
    parser.add_argument("--algo", default="auto", choices=["auto", "qlearning", "dqn"],
                        help="learner; auto: the tabular Q-learner for Discrete×Discrete envs, SB3 DQN otherwise")
    parser.add_argument("--timesteps", type=_timesteps, default=None, metavar="N",
                        help="env steps of training (default: the preset's n_timesteps); 50k and 1e5 work")
    parser.add_argument("--seed", type=int, default=0, metavar="S", help="random seed of the run (default 0)")
    parser.add_argument("--output", default="runs", metavar="DIR", help="root of the run folders (default runs/)")
    parser.add_argument("--hyperparams", nargs="+", default=[], metavar="KEY=VALUE",
                        help="override preset values; values are YAML, e.g. learning_rate=1e-3 "
                             "policy_kwargs='{net_arch: [64, 64]}'")
    parser.add_argument("--env-kwargs", nargs="+", default=[], metavar="KEY=VALUE",
                        help="keyword arguments for gymnasium.make, YAML values, e.g. is_slippery=true")
    parser.add_argument("--eval-episodes", type=_non_negative_int, default=None, metavar="N",
                        help="deterministic evaluation episodes after training (default: the preset's)")
    parser.add_argument("--n-envs", type=_positive_int, default=None, metavar="N",
                        help="parallel copies of the env for DQN (DummyVecEnv; default: the preset's, 1 "
                             "for most)")
    parser.add_argument("--device", default="auto", choices=["auto", "cpu", "cuda"],
                        help="torch device for DQN (default auto)")
    parser.add_argument("--threads", type=_positive_int, default=None, metavar="N",
                        help="torch threads (default: 1 for MLPs on vectors, every core for CNNs on images)")
    parser.add_argument("--checkpoint-every", type=_non_negative_int, default=None, metavar="N",
                        help="write a checkpoint every N steps, and at least every 10 minutes "
                             "(default: the preset's checkpoint_every; 0: every 10 minutes only)")
    parser.add_argument("--no-replay-checkpoint", action="store_true",
                        help="leave the DQN replay buffer out of checkpoints (a resumed run refills it)")
    parser.add_argument("--resume", metavar="RUN_DIR", default=None,
                        help="continue an interrupted, killed or crashed run (its folder or .partial folder) "
                             "from its last checkpoint, with the settings of its config.yaml")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="sb3-cv-rl", description="Train and evaluate agents on sb3-cv-rl environments.")
    commands = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    train = commands.add_parser("train", help="train an agent and write a run folder")
    add_train_arguments(train)

    evaluate = commands.add_parser("evaluate", help="play episodes with a trained model")
    evaluate.add_argument("model", metavar="RUN_DIR_OR_MODEL",
                          help="a run folder made by train.py (its best_model.zip where it has one, else "
                               "model.zip / qtable.npz), or a model file")
    evaluate.add_argument("--episodes", type=_positive_int, default=None, metavar="N",
                          help="episodes to play (default: the run's eval_episodes, or 10)")
    evaluate.add_argument("--seed", type=int, default=None, metavar="S",
                          help="seed of the first episode (default: the run's evaluation seed)")
    evaluate.add_argument("--epsilon", type=_probability, default=0.0, metavar="E",
                          help="at each step, a uniformly random action instead of the model's with "
                               "probability E (default 0: the model's own actions; DQN papers evaluate "
                               "Atari with 0.05)")
    evaluate.add_argument("--record", default=None, metavar="FILE.gif", help="write the first episode as a GIF")
    evaluate.add_argument("--fps", type=float, default=10.0, help="frames per second of the GIF (default 10)")
    evaluate.add_argument("--frame-step", type=_positive_int, default=1, metavar="N",
                          help="keep every N-th frame in the GIF, for a smaller file (default 1: all)")
    evaluate.add_argument("--env", default=None, metavar="ID",
                          help="env id, needed only for a model file without its run folder's config.yaml")
    evaluate.add_argument("--device", default="auto", choices=["auto", "cpu", "cuda"], help="torch device")
    evaluate.add_argument("--trust-pickle", action="store_true",
                          help="load the zip with SB3's own load, which unpickles its metadata and so can run "
                               "code: only for files you trust (needed for zips without a run folder)")
    evaluate.add_argument("--no-progress", action="store_true", help="no progress bar")

    record = commands.add_parser("record", help="write a GIF of random-action episodes of an env")
    record.add_argument("--env", required=True, metavar="ID", help="environment id")
    record.add_argument("--out", required=True, metavar="FILE.gif", help="GIF to write")
    record.add_argument("--episodes", type=_positive_int, default=1, metavar="N", help="episodes (default 1)")
    record.add_argument("--max-steps", type=_positive_int, default=200, metavar="N",
                        help="stop each episode after this many steps (default 200)")
    record.add_argument("--seed", type=int, default=0, metavar="S", help="seed (default 0)")
    record.add_argument("--env-kwargs", nargs="+", default=[], metavar="KEY=VALUE", help="as for train")
    record.add_argument("--fps", type=float, default=10.0, help="frames per second of the GIF (default 10)")
    record.add_argument("--frame-step", type=_positive_int, default=1, metavar="N",
                        help="keep every N-th frame in the GIF, for a smaller file (default 1: all)")

    commands.add_parser("list-envs", help="list this package's env ids with their spaces")
    return parser


def train_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="train.py", description="Train an agent on an environment and write a run folder.")
    add_train_arguments(parser)
    return parser


# -- commands ---------------------------------------------------------------------------
def run_train(args: argparse.Namespace) -> int:
    from sb3_cv_rl.training.presets import parse_assignments
    from sb3_cv_rl.training.trainer import TrainSettings, summary_line, train

    if args.resume is not None:
        given = [flag for flag, value in (("--env", args.env), ("--timesteps", args.timesteps),
                                          ("--hyperparams", args.hyperparams), ("--env-kwargs", args.env_kwargs),
                                          ("--eval-episodes", args.eval_episodes),
                                          ("--checkpoint-every", args.checkpoint_every)) if value]
        if given:
            raise UsageError(f"--resume continues a run with the settings of its config.yaml; give it without "
                             f"{', '.join(given)} (only --device, --threads and --no-progress apply)")
        summary = train(TrainSettings(env_id="", progress=not args.no_progress, device=args.device,
                                      threads=args.threads), resume_dir=args.resume)
        print(summary_line(summary))
        return 0
    if args.env is None:
        raise UsageError("--env ID is required (or --resume RUN_DIR to continue a run)")
    settings = TrainSettings(
        env_id=args.env,
        algo=args.algo,
        timesteps=args.timesteps,
        seed=args.seed,
        output=args.output,
        hyperparams=parse_assignments(args.hyperparams, "--hyperparams"),
        env_kwargs=parse_assignments(args.env_kwargs, "--env-kwargs"),
        eval_episodes=args.eval_episodes,
        n_envs=args.n_envs,
        device=args.device,
        progress=not args.no_progress,
        checkpoint_every=args.checkpoint_every,
        threads=args.threads,
        replay_checkpoint=not args.no_replay_checkpoint,
    )
    summary = train(settings)
    print(summary_line(summary))
    return 0


def _check_gif_name(path: str, flag: str) -> None:
    if Path(path).suffix.lower() != ".gif":
        raise UsageError(f"{flag} writes a GIF; give a file name ending in .gif, got {path!r}")


def _make_env_for(env_id: str, env_kwargs: dict, record: bool):
    """The env to play, rendering ``rgb_array`` frames when recording (checked to be possible)."""
    from sb3_cv_rl.training.env_factory import make_env

    env = make_env(env_id, env_kwargs, render_mode="rgb_array" if record else None)
    if record and "rgb_array" not in env.metadata.get("render_modes", []):
        raise UsageError(f"{env_id} cannot render rgb_array frames, so it cannot be recorded")
    return env


def run_evaluate(args: argparse.Namespace) -> int:
    from sb3_cv_rl.training.evaluation import EpsilonGreedy, evaluate, figures_text
    from sb3_cv_rl.training.loading import load_learner, locate_model, read_run_config
    from sb3_cv_rl.training.trainer import EVAL_SEED_OFFSET
    from sb3_cv_rl.training.video import save_gif

    run_dir, model_path = locate_model(Path(args.model))
    config = read_run_config(run_dir)
    env_id = args.env or config.get("env_id")
    if not env_id:
        raise UsageError(f"{model_path} has no config.yaml beside it; pass --env ID to say which env it plays")
    env_kwargs = config.get("env_kwargs") or {}
    episodes = args.episodes or config.get("eval_episodes") or 10
    seed = args.seed if args.seed is not None else int(config.get("seed", 0)) + EVAL_SEED_OFFSET
    if args.record:
        _check_gif_name(args.record, "--record")

    env = _make_env_for(env_id, env_kwargs, record=bool(args.record))
    algo, model = load_learner(model_path, env=env, trust_pickle=args.trust_pickle, device=args.device,
                               env_id=env_id)
    if args.epsilon > 0:
        model = EpsilonGreedy(model, env.action_space, args.epsilon, seed=seed)
    result = evaluate(model, env, episodes, seed=seed, record_episodes=1 if args.record else 0,
                      progress_bar=not args.no_progress and episodes >= 50)
    env.close()
    summary = {"env_id": env_id, "algo": algo, "model": str(model_path), "seed": seed, **result.summary()}
    if args.epsilon > 0:
        summary["epsilon"] = args.epsilon
    if args.record:
        summary["recorded"] = str(save_gif(result.frames[::args.frame_step], args.record, fps=args.fps))
    print(json.dumps(summary, indent=2))
    gif = f" | GIF: {summary['recorded']}" if args.record else ""
    random_actions = f", random actions with probability {args.epsilon}" if args.epsilon > 0 else ""
    print(f"{env_id} {algo}: {figures_text(summary)} over {result.episodes} episodes{random_actions}{gif}")
    return 0


def run_record(args: argparse.Namespace) -> int:
    import gymnasium as gym

    from sb3_cv_rl.training.evaluation import RandomAgent, evaluate
    from sb3_cv_rl.training.presets import parse_assignments
    from sb3_cv_rl.training.video import save_gif

    _check_gif_name(args.out, "--out")
    env = _make_env_for(args.env, parse_assignments(args.env_kwargs, "--env-kwargs"), record=True)
    env = gym.wrappers.TimeLimit(env, args.max_steps)
    env.action_space.seed(args.seed)
    result = evaluate(RandomAgent(env.action_space), env, args.episodes, seed=args.seed,
                      record_episodes=args.episodes)
    env.close()
    frames = result.frames[::args.frame_step]
    path = save_gif(frames, args.out, fps=args.fps)
    print(f"{args.env}: {args.episodes} random-action episode(s), {len(frames)} frames, "
          f"returns {', '.join(f'{r:.2f}' for r in result.returns)} -> {path}")
    return 0


def run_list_envs(args: argparse.Namespace) -> int:
    import gymnasium as gym

    from sb3_cv_rl.registration import registered_ids

    rows = []
    for env_id in registered_ids():
        env = gym.make(env_id)
        rows.append((env_id, str(env.observation_space), str(env.action_space)))
        env.close()
    width = max(len(row[0]) for row in rows)
    print(f"{'id':<{width}}  observation space | action space")
    for env_id, observation, action in rows:
        print(f"{env_id:<{width}}  {observation} | {action}")
    return 0


COMMANDS = {"train": run_train, "evaluate": run_evaluate, "record": run_record, "list-envs": run_list_envs}


def _run(parser: argparse.ArgumentParser, argv: Sequence[str] | None) -> int:
    """Parse and run a command; a :class:`UsageError` becomes one line on stderr and exit 2."""
    try:
        args = parser.parse_args(argv)
        return COMMANDS[getattr(args, "command", "train")](args)
    except UsageError as error:
        print(f"error: {error}", file=sys.stderr)
        return EXIT_USAGE


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``sb3-cv-rl`` console script."""
    return _run(build_parser(), argv)


def train_main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``train.py``: the ``train`` command's arguments only."""
    return _run(train_parser(), argv)


if __name__ == "__main__":
    sys.exit(main())
