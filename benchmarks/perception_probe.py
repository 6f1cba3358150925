"""Can a features extractor learn, from sb3_cv_rl/Driving-v0's observations, when its teacher
brakes for a contested intersection? A supervised probe, apart from reinforcement learning.

The drives are the `cruise` driver's (lane keeping at 7.9 m/s, braking only for the car ahead:
what the learned agents are seen doing), or with --driver teacher the teacher's own, with
--epsilon of the actions random. The cruise driver's do not depend on the images, so every
image size gets the same drives; on them the ego meets every intersection at 7.9 m/s, where a
cautious teacher brakes for free and contested ones alike. On the teacher's own the ego meets
them at the teacher's speeds, where only the contested ones call for braking (a sighted
teacher sees what images of the probe's size show). Every observation is labelled
with the action --teacher (rules-visible: the preset's label) would take there (TeacherAction)
and with the simulator's intersection label. Each probe is a MultiSensorExtractor and the
preset's Q-network head (Linear 256, ReLU, 9 outputs) trained with cross-entropy on the first
drives (episodes seeded --seed) and measured there and on others (seeded --seed + 1,000), in
teacher_agreement.py's table: per intersection label, the share where the predicted
acceleration is the teacher's and, of the steps where the teacher brakes, the share where the
probe brakes too. Each probe's rows are printed as soon as it is trained. With
--drive-episodes N each probe also drives, its most likely action at every step (a policy
cloned from the teacher's labels, no reinforcement learning), the N episodes seeded 10,000 +
--seed that benchmarks/driving_agent.py evaluates its agents on.

A probe that sees the cars will brake for a contested intersection; one that does not can learn
only what the state vector shows (the car ahead, the lane).

    python benchmarks/perception_probe.py                          # state, small@64, small@96
    python benchmarks/perception_probe.py --probes small@64 nature@64 --train-steps 20000
    python benchmarks/perception_probe.py --probes state small@64 small@64x3 --epochs 20
    python benchmarks/perception_probe.py --teacher rules-visible-cautious --driver teacher --epochs 20
    python benchmarks/perception_probe.py --teacher rules-visible-cautious --driver teacher --drive-episodes 20
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
import torch
from driving_agent import ENV_ID
from stable_baselines3.common.preprocessing import preprocess_obs
from teacher_agreement import agreement_rows
from timing import Parser, positive_int
from tqdm.auto import tqdm

from sb3_cv_rl.envs.driving.labels import ACTION_CLASSES, IntersectionLabel, TeacherAction
from sb3_cv_rl.envs.driving.rules_driver import RulesDriver
from sb3_cv_rl.policies import MultiSensorExtractor
from sb3_cv_rl.training.demonstrations import TEACHERS
from sb3_cv_rl.training.env_factory import make_env
from sb3_cv_rl.training.evaluation import evaluate
from sb3_cv_rl.training.trainer import EVAL_SEED_OFFSET

TEST_SEED_OFFSET = 1_000
DEFAULT_OBS_SIZE = 64


def parse_probe(text: str) -> tuple[str, int, int]:
    """``state`` (the state vector alone) or ``CNN@SIZE[xSTACK]`` (every key, images of SIZE
    pixels, the last STACK frames): (cnn, size, stack)."""
    if text == "state":
        return text, DEFAULT_OBS_SIZE, 1
    cnn, _, rest = text.partition("@")
    size, _, stack = rest.partition("x")
    if cnn not in ("small", "nature", "book") or not size.isdigit() or not (stack or "1").isdigit():
        raise ValueError(f"probe {text!r}: give 'state' or CNN@SIZE[xSTACK] with CNN small, nature or book, "
                         "e.g. small@96 or small@64x3")
    return cnn, int(size), int(stack or 1)


def probe_env(obs_size: int, stack: int) -> Any:
    """The driving env with images of ``obs_size`` pixels and the last ``stack`` frames of every key."""
    return make_env(ENV_ID, {"obs_size": obs_size, "frame_stack": stack})


def collect(obs_size: int, stack: int, steps: int, seed: int, epsilon: float,
            teacher: str, driver_name: str) -> tuple[Any, dict[str, np.ndarray], np.ndarray]:
    """The observations (images of ``obs_size`` pixels, the last ``stack`` frames) of ``steps``
    steps of the drives of ``driver_name`` (``cruise`` or ``teacher``) from episodes seeded
    ``seed``, and per step (intersection label, the action of ``teacher``, a name of TEACHERS)."""
    env = IntersectionLabel(TeacherAction(probe_env(obs_size, stack), TEACHERS[teacher]()))
    driver = RulesDriver(env, intersections=False)
    rng = np.random.default_rng(seed)
    space = env.observation_space
    observations = {key: np.empty((steps, *box.shape), box.dtype) for key, box in space.spaces.items()}
    labels = np.empty((steps, 2), np.int64)
    obs, info = env.reset(seed=seed)
    desc = f"{driver_name} drives at {obs_size} px x {stack}, seed {seed}"
    for step in tqdm(range(steps), desc=desc, mininterval=1.0):
        for key, value in obs.items():
            observations[key][step] = value
        labels[step] = info["intersection"], info["teacher_action"]
        if rng.random() < epsilon:
            action = int(rng.integers(len(ACTION_CLASSES)))
        else:
            action = info["teacher_action"] if driver_name == "teacher" else driver.predict(obs)[0]
        obs, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            obs, info = env.reset()
    return space, observations, labels


class Probe(torch.nn.Module):
    """A MultiSensorExtractor and the preset's Q-network head, giving 9 action logits."""

    def __init__(self, space: Any, cnn: str, image_shift: int = 0) -> None:
        super().__init__()
        keys = ["state"] if cnn == "state" else None
        self.space = space
        self.extractor = MultiSensorExtractor(space, cnn="small" if cnn == "state" else cnn, keys=keys,
                                              image_shift=image_shift)
        self.head = torch.nn.Sequential(torch.nn.Linear(self.extractor.features_dim, 256), torch.nn.ReLU(),
                                        torch.nn.Linear(256, len(ACTION_CLASSES)))

    def forward(self, observations: dict[str, np.ndarray]) -> torch.Tensor:
        tensors = {key: torch.as_tensor(value) for key, value in observations.items()}
        return self.head(self.extractor(preprocess_obs(tensors, self.space)))

    @torch.no_grad()
    def predict(self, obs: dict[str, np.ndarray], state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[int, None]:
        """SB3's ``predict`` for one observation: the most likely action."""
        return int(self({key: value[None] for key, value in obs.items()}).argmax()), None


def batches(n: int, batch_size: int, rng: np.random.Generator | None = None):
    order = np.arange(n) if rng is None else rng.permutation(n)
    for start in range(0, n, batch_size):
        yield order[start:start + batch_size]


def train_probe(cnn: str, space: Any, data: dict[str, np.ndarray], labels: np.ndarray, epochs: int,
                seed: int, image_shift: int = 0) -> Probe:
    """A probe trained on ``labels``' actions, returned in eval mode (images as they are)."""
    torch.manual_seed(seed)
    probe = Probe(space, cnn, image_shift)
    optimizer = torch.optim.Adam(probe.parameters(), lr=3e-4)
    rng = np.random.default_rng(seed)
    targets = torch.as_tensor(labels[:, 1])
    for _ in tqdm(range(epochs), desc=f"training {cnn}", mininterval=1.0):
        for index in batches(len(labels), 128, rng):
            loss = torch.nn.functional.cross_entropy(probe({k: v[index] for k, v in data.items()}), targets[index])
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
    return probe.eval()


@torch.no_grad()
def predict(probe: Probe, data: dict[str, np.ndarray], n: int) -> np.ndarray:
    return np.concatenate([probe({k: v[index] for k, v in data.items()}).argmax(1).numpy()
                           for index in batches(n, 1024)])


def main() -> None:
    parser = Parser(description=__doc__.splitlines()[0])
    parser.add_argument("--probes", nargs="+", default=["state", "small@64", "small@96"],
                        help="'state' or CNN@SIZE[xSTACK] (default: state small@64 small@96)")
    parser.add_argument("--train-steps", type=positive_int, default=40_000, help="training drives' steps (40,000)")
    parser.add_argument("--test-steps", type=positive_int, default=10_000, help="test drives' steps (10,000)")
    parser.add_argument("--epochs", type=positive_int, default=5, help="passes over the training drives (5)")
    parser.add_argument("--epsilon", type=float, default=0.1, help="share of random actions in the drives (0.1)")
    parser.add_argument("--teacher", choices=TEACHERS, default="rules-visible",
                        help="whose actions label the observations (rules-visible)")
    parser.add_argument("--driver", choices=("cruise", "teacher"), default="cruise",
                        help="whose drives: the cruise driver's or the teacher's own (cruise)")
    parser.add_argument("--drive-episodes", type=int, default=0,
                        help="episodes each probe drives after training, seeded 10,000 + SEED (0: none)")
    parser.add_argument("--image-shift", type=int, default=0,
                        help="DrQ's augmentation while training: shift the images by up to N pixels (0: none)")
    parser.add_argument("--seed", type=int, default=0, help="training drives seeded SEED, test SEED + 1,000 (0)")
    args = parser.parse_args()
    try:
        probes = [parse_probe(text) for text in args.probes]
    except ValueError as error:
        parser.error(str(error))
    if args.drive_episodes < 0:
        parser.error(f"--drive-episodes {args.drive_episodes}: give a number of episodes >= 0")
    if args.image_shift < 0:
        parser.error(f"--image-shift {args.image_shift}: give a number of pixels >= 0")
    if not 0 <= args.epsilon <= 1:
        parser.error(f"--epsilon {args.epsilon}: give a share from 0 to 1")
    for cnn, size, stack in probes:  # an image size the env refuses, or too small for the CNN: before any drive
        try:
            Probe(probe_env(size, stack).observation_space, cnn)
        except ValueError as error:
            parser.error(f"probe {cnn}@{size}x{stack}: {error}")
    torch.set_num_threads(1)

    print(f"Probes trained on {args.train_steps:,} steps ({args.epochs} epochs), measured there and on "
          f"{args.test_steps:,} others; the teacher is {args.teacher}, the drives the {args.driver} driver's"
          + (f"; images shifted by up to {args.image_shift} pixels in training" if args.image_shift else "") + "\n")
    print("| probe | drives | action alike | none: acceleration alike | free: acceleration alike "
          "| contested: acceleration alike | contested: teacher brakes (steps) | contested: the probe brakes too "
          "| training (s) | driving: route completion / collisions |")
    print("| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |", flush=True)
    drives: dict[tuple[int, int], tuple] = {}
    for cnn, size, stack in probes:
        if (size, stack) not in drives:  # one set of drives in memory at a time
            drives = {(size, stack): (collect(size, stack, args.train_steps, args.seed, args.epsilon, args.teacher,
                                              args.driver),
                                      collect(size, stack, args.test_steps, args.seed + TEST_SEED_OFFSET,
                                              args.epsilon, args.teacher, args.driver))}
        (space, train_obs, train_labels), (_, test_obs, test_labels) = drives[size, stack]
        start = time.perf_counter()
        probe = train_probe(cnn, space, train_obs, train_labels, args.epochs, args.seed, args.image_shift)
        seconds = time.perf_counter() - start
        name = cnn if cnn == "state" else f"{cnn}@{size}" + (f"x{stack}" if stack > 1 else "")
        driving = "–"
        if args.drive_episodes:
            result = evaluate(probe, probe_env(size, stack), args.drive_episodes,
                              seed=args.seed + EVAL_SEED_OFFSET).summary()
            driving = f"{result['route_completion']:.3f} / {result['collision_rate']:.2f}"
        measured = (("training", train_obs, train_labels), ("test", test_obs, test_labels))
        for drives_name, observations, labels in measured:
            predicted = predict(probe, observations, len(labels))
            rows = {row["label"]: row for row in agreement_rows(np.column_stack([labels, predicted]).tolist())}
            contested = rows["contested"]
            print(f"| {name} | {drives_name} | {np.mean(predicted == labels[:, 1]):.2f} "
                  f"| {rows['none']['acceleration']:.2f} | {rows['free']['acceleration']:.2f} "
                  f"| {contested['acceleration']:.2f} | {contested['teacher_brakes']} "
                  f"| {contested['agent_brakes_too']:.2f} | {seconds:.0f} | {driving} |", flush=True)


if __name__ == "__main__":
    main()
