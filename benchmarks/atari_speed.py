"""Pong's speed beside SB3's Atari pipeline and rl-zoo3's DQN settings, in one process.

Four tables, each figure the median of ``--repeats`` runs taken round-robin:

1. env steps/s of ``sb3_cv_rl/Pong-v0`` with one env (book and nature preprocessing);
2. steps/s (summed over envs) of ``make_atari_vec_env(preprocessing="nature")``, which runs
   ale-py's C++ vector env, beside SB3's ``make_atari_env`` + ``VecFrameStack(4)`` (Python
   wrappers in a ``DummyVecEnv``) at the same env counts: the same pipeline (30 no-op starts,
   frame skip 4 with max-pooling, 84×84 grayscale, sticky actions 0.25); ale-py's vector env
   stepped alone, without the SB3 adapter (the native path's ceiling); and
   ``make_atari_vec_env(preprocessing="book")`` (the book's wrappers in a ``DummyVecEnv``);
3. DQN training steps/s (acting, storing and one gradient step every 4 env steps) of our
   preset (80×80 book frames, 4 envs acting in one batch, plain DQN targets, 3-step returns,
   100,000 transitions in ``LeanReplayBuffer``), the same with Double-DQN targets, the same on
   one env (``train_freq: 4``), the preset with SB3's ``NStepReplayBuffer`` (the same samples,
   every next frame stack stored apart), the same with 1-step targets and each frame stored
   once (SB3's ``optimize_memory_usage``), the preset with ``ImageExtractor``'s small CNN in
   place of NatureCNN, and rl-zoo3's Atari DQN settings (84×84 AtariWrapper frames,
   ``VecFrameStack(4)``, one env, plain DQN). All start learning after 1,000 steps here, so
   that the timing covers learning;
4. one gradient step alone, in milliseconds, for our preset, the same with Double-DQN targets,
   with the small CNN, and rl-zoo3's settings, and the hours that the preset's 250,000
   gradient steps take at that rate: the floor under a 1,000,000-step run, before any acting.

    python benchmarks/atari_speed.py             # 4 to 8 minutes, by the day
    python benchmarks/atari_speed.py --quick     # a rough look
    python benchmarks/atari_speed.py --cpu -1    # all cores (the native env uses them)
"""

from __future__ import annotations

import os
import statistics
import time
import warnings
from collections.abc import Callable

import gymnasium as gym
import numpy as np
from timing import Parser, core, pin_to, positive_int, time_random_steps

import sb3_cv_rl  # noqa: F401  (registers sb3_cv_rl/Pong-v0)

parser = Parser(description=__doc__.split("\n\n")[0])
parser.add_argument("--steps", type=positive_int, default=4000, help="env steps per run of the env tables")
parser.add_argument("--train-steps", type=positive_int, default=2000, help="env steps of DQN learning per run")
parser.add_argument("--envs", type=positive_int, nargs="+", default=[1, 4, 8], help="env counts of table 2")
parser.add_argument("--repeats", type=positive_int, default=3, help="runs per case; the median is reported")
parser.add_argument("--quick", action="store_true", help="fewer steps and one run")
parser.add_argument("--cpu", type=core, default=0, help="pin the process to this CPU core (-1: no pinning)")
args = parser.parse_args()
if args.quick:
    args.steps, args.train_steps, args.repeats = 1500, 800, 1
pin_to(args.cpu)
warnings.filterwarnings("ignore")
import torch  # noqa: E402

torch.set_num_threads(len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else 1)


def medians(cases: dict[str, Callable[[int], float]]) -> dict[str, float]:
    """Each case's median over ``--repeats`` runs, round-robin (run ``r`` gets seed ``r``)."""
    results: dict[str, list[float]] = {name: [] for name in cases}
    for repeat in range(args.repeats):
        for name, run in cases.items():
            results[name].append(run(repeat))
    return {name: statistics.median(values) for name, values in results.items()}


def single_env(preprocessing: str) -> Callable[[int], float]:
    def run(seed: int) -> float:
        env = gym.make("sb3_cv_rl/Pong-v0", preprocessing=preprocessing)
        elapsed = time_random_steps(env, args.steps, seed)
        env.close()
        return args.steps / elapsed

    return run


def sb3_atari_vec_env(n_envs: int, seed: int):
    from stable_baselines3.common.env_util import make_atari_env
    from stable_baselines3.common.vec_env import VecFrameStack

    # SB3's AtariWrapper: no-op starts, frame skip 4 with max-pooling, 84x84 grayscale; no
    # reward clipping, life-loss ends or FIRE resets, so that it is the same pipeline as ours
    venv = make_atari_env("ALE/Pong-v5", n_envs=n_envs, seed=seed,
                          env_kwargs={"frameskip": 1, "repeat_action_probability": 0.25},
                          wrapper_kwargs={"clip_reward": False, "terminal_on_life_loss": False})
    return VecFrameStack(venv, 4)


def vec_steps(build: Callable[[int, int], object], n_envs: int) -> Callable[[int], float]:
    def run(seed: int) -> float:
        venv = build(n_envs, seed)
        venv.reset()  # type: ignore[attr-defined]
        rng = np.random.default_rng(seed)
        rounds = max(args.steps // n_envs, 1)
        actions = rng.integers(0, 6, size=(rounds, n_envs))
        start = time.perf_counter()
        for row in actions:
            venv.step(row)  # type: ignore[attr-defined]
        elapsed = time.perf_counter() - start
        venv.close()  # type: ignore[attr-defined]
        return rounds * n_envs / elapsed

    return run


def ours(preprocessing: str) -> Callable[[int, int], object]:
    """``make_atari_vec_env`` with ``preprocessing``: "nature" runs ale-py's native vector env,
    "book" the Python wrappers."""

    def build(n_envs: int, seed: int):
        from sb3_cv_rl.envs.atari import make_atari_vec_env

        return make_atari_vec_env("ALE/Pong-v5", n_envs=n_envs, seed=seed, preprocessing=preprocessing)

    return build


def ale_alone(n_envs: int, seed: int):
    """ale-py's ``AtariVectorEnv`` with the native path's settings, stepped without the SB3
    adapter: the native path's ceiling."""
    from sb3_cv_rl.envs.atari import native_atari_vec_env

    return native_atari_vec_env("ALE/Pong-v5", n_envs=n_envs, seed=seed).vector_env


# ImageExtractor's small CNN (Conv 8/4 -> 16, 4/2 -> 32, 128 features) in place of NatureCNN,
# straight to the Q-values; the rest of the preset's policy_kwargs (its optimiser) stays.
SMALL_CNN = {"features_extractor_class": "ImageExtractor", "features_extractor_kwargs": {"cnn": "small"},
             "net_arch": []}


#: Our cases: --hyperparams overrides of the Pong-v0 preset, and the env count (None: the preset's).
OURS: dict[str, tuple[dict, int | None]] = {
    "ours": ({}, None),
    "ours double": ({"double_q": True}, None),
    "ours 1 env double": ({"double_q": True, "train_freq": 4}, 1),
    "ours nstep": ({"replay_buffer_class": None}, None),
    "ours 1-step": ({"n_steps": 1, "optimize_memory_usage": True, "replay_buffer_class": None}, None),
    "ours small": ({"policy_kwargs": SMALL_CNN}, None),
}


def dqn_model(which: str, seed: int):
    """A DQN learner with our preset or one of the changes of ``OURS`` ("ours double":
    Double-DQN targets; "ours 1 env double": the same on one env, a gradient step every 4 of its
    steps; "ours nstep": SB3's NStepReplayBuffer, which keeps every next frame stack apart, in
    place of LeanReplayBuffer; "ours 1-step": 1-step targets in SB3's ReplayBuffer, frames
    stored once; "ours small": the small CNN of ``ImageExtractor`` in place of NatureCNN), or
    rl-zoo3's Atari settings ("zoo"), learning after 1,000 steps."""
    from stable_baselines3 import DQN

    from sb3_cv_rl.policies import DoubleDQN
    from sb3_cv_rl.training import algorithms
    from sb3_cv_rl.training.env_factory import make_vec_env
    from sb3_cv_rl.training.presets import resolve_preset

    if which in OURS:
        overrides, n_envs = OURS[which]
        preset = resolve_preset("dqn", "sb3_cv_rl/Pong-v0", {}, algorithms.learner_keys("dqn"))
        if "policy_kwargs" in overrides:  # the preset's optimiser stays
            overrides = {"policy_kwargs": {**preset.learner_kwargs.get("policy_kwargs", {}),
                                           **overrides["policy_kwargs"]}}
        preset = resolve_preset("dqn", "sb3_cv_rl/Pong-v0", overrides, algorithms.learner_keys("dqn"))
        env = make_vec_env("sb3_cv_rl/Pong-v0", {}, preset.n_envs if n_envs is None else n_envs, seed)
        kwargs = algorithms.dqn_kwargs(preset.learner_kwargs, env.observation_space)
        kwargs.update(learning_starts=1000)
        return (DoubleDQN if preset.double_q else DQN)("CnnPolicy", env, seed=seed, device="cpu", **kwargs)
    # rl-zoo3's hyperparams/dqn.yml, atari: buffer 10k, lr 1e-4, batch 32, train every
    # 4, target every 1,000, exploration 0.1 to 0.01, no optimize_memory_usage
    return DQN("CnnPolicy", sb3_atari_vec_env(1, seed), buffer_size=10_000, learning_rate=1e-4, batch_size=32,
               learning_starts=1000, target_update_interval=1000, train_freq=4, gradient_steps=1,
               exploration_fraction=0.1, exploration_final_eps=0.01, optimize_memory_usage=False,
               seed=seed, device="cpu")


def dqn_training(which: str) -> Callable[[int], float]:
    """Env steps/s of ``learn`` once learning has started, with our preset or rl-zoo3's."""

    def run(seed: int) -> float:
        model = dqn_model(which, seed)
        model.learn(1000)  # fill to learning_starts
        start = time.perf_counter()
        model.learn(args.train_steps, reset_num_timesteps=False)
        elapsed = time.perf_counter() - start
        model.env.close()
        return args.train_steps / elapsed

    return run


def gradient_step(which: str) -> Callable[[int], float]:
    """Milliseconds of one gradient step (a batch of 32 sampled, targets, loss, backward,
    Adam) alone, with no acting or storing: the part of learning that only fewer or cheaper
    gradient steps shorten."""

    def run(seed: int) -> float:
        model = dqn_model(which, seed)
        model.learn(1100)  # past learning_starts, so the optimiser has run
        steps = max(args.train_steps // 4, 10)
        start = time.perf_counter()
        model.train(gradient_steps=steps, batch_size=model.batch_size)
        elapsed = time.perf_counter() - start
        model.env.close()
        return 1000 * elapsed / steps

    return run


def table(title: str, header: tuple[str, ...], rows: list[tuple[str, ...]]) -> None:
    print(f"\n{title}")
    widths = [max(len(str(cell)) for cell in column) for column in zip(header, *rows)]
    for row in (header, tuple("-" * width for width in widths), *rows):
        print("  ".join(str(cell).ljust(width) for cell, width in zip(row, widths)))


cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
print(f"{args.repeats} run(s) per case, medians; {cores} core(s); torch {torch.__version__}, "
      f"{torch.get_num_threads()} thread(s)")

single = medians({preprocessing: single_env(preprocessing) for preprocessing in ("book", "nature")})
table("1. sb3_cv_rl/Pong-v0, one env, random actions", ("preprocessing", "steps/s"),
      [(name, f"{value:,.0f}") for name, value in single.items()])

cases: dict[str, Callable[[int], float]] = {}
for n_envs in args.envs:
    cases[f"native {n_envs}"] = vec_steps(ours("nature"), n_envs)
    cases[f"ale {n_envs}"] = vec_steps(ale_alone, n_envs)
    cases[f"sb3 {n_envs}"] = vec_steps(sb3_atari_vec_env, n_envs)
    cases[f"book {n_envs}"] = vec_steps(ours("book"), n_envs)
vec = medians(cases)
table("2. make_atari_vec_env as an SB3 VecEnv, steps/s over all envs",
      ("envs", "nature: native", "nature: SB3 make_atari_env + VecFrameStack", "ratio",
       "ale-py's vector env alone (ratio to SB3's)", "book: Python wrappers"),
      [(str(n), f"{vec[f'native {n}']:,.0f}", f"{vec[f'sb3 {n}']:,.0f}", f"{vec[f'native {n}'] / vec[f'sb3 {n}']:.2f}x",
        f"{vec[f'ale {n}']:,.0f} ({vec[f'ale {n}'] / vec[f'sb3 {n}']:.2f}x)", f"{vec[f'book {n}']:,.0f}")
       for n in args.envs])

TRAINING_CASES = {
    "ours": "our Pong-v0 preset (80x80, 4 envs in one batch, plain DQN, 3-step)",
    "ours double": "the preset with Double-DQN targets",
    "ours 1 env double": "the same on one env (train_freq 4)",
    "ours nstep": "the preset with SB3's NStepReplayBuffer (next frames stored apart)",
    "ours 1-step": "the preset with 1-step targets, frames stored once",
    "ours small": "the preset with ImageExtractor's small CNN",
    "zoo": "rl-zoo3 Atari DQN (84x84 AtariWrapper, one env)",
}
training = medians({which: dqn_training(which) for which in TRAINING_CASES})
table("3. DQN learning, env steps/s (one gradient step of batch 32 every 4 env steps)",
      ("settings", "steps/s", "ratio to rl-zoo3", "ratio to the preset"),
      [(label, f"{training[which]:.1f}", f"{training[which] / training['zoo']:.2f}x",
        f"{training[which] / training['ours']:.2f}x") for which, label in TRAINING_CASES.items()])

steps = medians({which: gradient_step(which) for which in ("ours", "ours double", "ours small", "zoo")})
GRADIENT_STEPS = 250_000  # the preset's 1,000,000 env steps, one gradient step every 4
table(f"4. One gradient step alone (batch 32), and {GRADIENT_STEPS:,} of them: the preset's 1,000,000 env steps",
      ("settings", "ms", f"hours for {GRADIENT_STEPS:,}"),
      [(label, f"{steps[which]:.1f}", f"{steps[which] * GRADIENT_STEPS / 3.6e6:.2f}") for which, label in
       (("ours", "our Pong-v0 preset (80x80, plain DQN)"), ("ours double", "the same with Double-DQN targets"),
        ("ours small", "the preset with ImageExtractor's small CNN"), ("zoo", "rl-zoo3 Atari DQN (84x84, plain DQN)"))])
