"""Driving agents side by side on sb3_cv_rl/Driving-v0: the same steps, training seeds and
evaluation seeds for

  random      random actions (no training)
  rules       a hand-written driver that reads the simulator's state (no training, not an
              agent one could deploy: the upper reference): steers on the lane error, holds
              7.9 m/s, and slows and stops only for an intersection that a crossing car holds
              or will ask for before the ego is on it; brakes for the car ahead
  rules-visible  the rules driver reacting only to the cars its observation shows (the LIDAR
              or dashcam image changes without the car): what a driver that perceived the
              images perfectly, with no memory, could reach
  rules-visible-cautious  rules-visible crossing the intersections it finds free at 5.5 m/s
              instead of 7.9 (RulesDriver(cautious=True)): slow enough to stop for a car that
              shows in the images only late
  rules-visible-yielding  rules-visible-cautious that never goes first onto a contested
              intersection (RulesDriver(go_first=False)): it brakes for every car it sees contest
              it, also where it can no longer stop before it
  cruise      the rules driver without its intersection rules: it keeps its lane at 7.9 m/s and
              brakes only for the car ahead in its lane (what the learned agents are seen doing)
  state       DQN on the state vector alone (observations=[state], MultiSensorExtractor's MLP)
  combined    DQN with SB3's stock CombinedExtractor (NatureCNN per image, state flattened)
  multi       DQN with MultiSensorExtractor, concat (train.py's preset without its teacher's labels,
              with SB3's Huber threshold of 1)
  book-sum    DQN with the book's design: book CNNs, branches added (fusion="sum", 512 wide)
  stacked     multi on the last 3 frames of every key (frame_stack=3: motion, e.g. crossing cars)
  n-step      multi with 3-step returns (n_steps=3 in LeanDictReplayBuffer)
  n-step-10   multi with 10-step returns (n_steps=10)
  crash-1000  multi with a collision costing 1000 instead of 200 (reward_weights={r_collision: 1000});
              its mean return is under those weights, its route completion and collisions compare
  dqfd        multi learning from the rules driver's drives as well as its own (DQfD): the rules driver
              drives 20,000 of the agent's steps first, 5,000 gradient steps on them alone, then a
              quarter of every batch is theirs, with a large-margin loss (0.8) towards the rules
              driver's action; exploration from 0.1 instead of 1, as the agent starts off driving
  lidar-40m   multi with LIDAR images of a 48 m square, 40 m of it ahead (obs_range=48, d_behind=8:
              0.75 m a pixel), where the default shows 20 m: far enough to stop, braking at 1 m/s²,
              for a car in an intersection before reaching it
  dqfd-lidar-40m  dqfd on lidar-40m's LIDAR images: the crossing cars that tell a held
              intersection from a free one come into view before the car must brake for them
  dqfd-visible-lidar-40m  dqfd-lidar-40m taught by rules-visible instead of rules: a
              teacher whose actions follow from what the learner's images show
  aux         multi whose features also learn to predict the simulator's label of the next
              intersection within 40 m (none, free, contested: what the rules driver slows for),
              a cross-entropy of weight 1 beside the TD loss (AuxiliaryDQN); the label is given
              at training time only
  aux-0.1     aux with the cross-entropy at weight 0.1
  aux-0.01    aux at weight 0.01, where the TD loss (of rewards scaled by 0.01) is not outweighed
  teacher-visible  multi whose Q-values also learn to rank first, on every
              state its own drives visit, the action rules-visible would take there (AuxiliaryDQN
              with the teacher's action as the label, DQfD's large-margin loss 0.8 at weight 1; as
              in DAgger, the teacher labels the learner's states); the label is given at training
              time only
  teacher     teacher-visible labelled by rules, which also sees the cars the images hide
  teacher-visible-lidar-40m  teacher-visible on lidar-40m's LIDAR images, where the cars that
              hold an intersection show as blobs from 25-40 m (the teacher sees through them too)
  state-teacher-visible  teacher-visible on the state vector alone: what the images add to a
              learner taught by the same labels
  teacher-visible-cautious  teacher-visible labelled by rules-visible-cautious
  teacher-visible-yielding  teacher-visible labelled by rules-visible-yielding
  teacher-visible-cautious-w3, -w10  teacher-visible-cautious with the labels' loss at weight 3
              or 10 instead of 1: nearer to cloning the teacher
  teacher-visible-shift, teacher-visible-cautious-shift  teacher-visible and
              teacher-visible-cautious with DrQ's augmentation: in every gradient step each image
              is shifted by up to 4 pixels (MultiSensorExtractor(image_shift=4)); acting and
              evaluating see the images as they are
  teacher-visible-cautious-drives  teacher-visible-cautious where the teacher also drives a
              share of the training episodes (DAgger's mixture): half of them at the start,
              falling linearly to none at 100,000 steps (auxiliary.teacher_drives: 0.5)
  teacher-visible-traffic-20, teacher-visible-cautious-traffic-20  teacher-visible and
              teacher-visible-cautious trained among 20 traffic cars instead of 10
              (train_env_kwargs: twice the steps before a contested intersection); evaluated
              on the default 10 as every agent
  teacher-visible-x2, teacher-visible-cautious-x2  teacher-visible and teacher-visible-cautious
              with a gradient step every 2 env steps instead of 4
  teacher-visible-route, teacher-visible-cautious-route  teacher-visible and
              teacher-visible-cautious with the route key beside the images and the state: the
              map's distance to the route's next intersection, its turn and whether other lanes
              cross it (what a navigation map knows), so that the images need show only the cars
  teacher-visible-crash-1000, teacher-visible-cautious-crash-1000  teacher-visible and
              teacher-visible-cautious with a collision costing 1000 instead of 200 in the
              training envs' reward (train_env_kwargs; the evaluations keep the env's reward)
  teacher-visible-score, teacher-visible-cautious-score  teacher-visible and
              teacher-visible-cautious keeping the model of the best driving score (CARLA's
              leaderboard score: route completion times a collision's penalty) in the periodic
              evaluations and the final choice, instead of the best mean return (select_by)
  teacher-visible-huber-20, teacher-visible-huber-20-crash-1000  teacher-visible with the
              TD loss's Huber threshold at 20 instead of 1 (huber_delta): a large TD error, a
              collision's, pulls harder than a small one; and the same with a collision
              costing 1000 instead of 200 in training
  teacher-visible-cautious-huber-20, teacher-visible-cautious-huber-20-crash-1000  the same
              two with the cautious teacher's labels (teacher-visible-cautious); the first is
              train.py's preset
  teacher-visible-cautious-huber-5  the preset with a Huber threshold of 5: a collision's
              TD error pulls harder than a small one, the largest errors are capped
  teacher-visible-cautious-huber-20-buffer-200k  the preset keeping all 200,000 transitions
              in its replay buffer instead of the last 100,000 (buffer_size), so the labels'
              loss keeps seeing the contested intersections of the first half
  teacher-visible-cautious-huber-20-eps-0, teacher-visible-cautious-huber-20-eps-0.05  the
              preset exploring down to a final ε of 0 and of 0.05 instead of 0.02
              (exploration_final_eps): training drives as the greedy evaluations drive, and
              drives with more of the random actions that throw the preset's agent off
  teacher-visible-cautious-huber-20-w3, teacher-visible-cautious-huber-20-margin-2  the preset
              with the labels' loss at weight 3 instead of 1, and with a large margin of 2
              instead of 0.8 (auxiliary: weight, margin)
  teacher-visible-cautious-huber-20-repeat-2, -repeat-4  the preset deciding every 0.2 and 0.4 s
              (the env's action_repeat: 2 and 4), on the same steps of dt (--steps divided by
              the repeat), gradient steps and schedules in seconds of driving
  teacher-visible-cautious-huber-20-al-0.9  the preset with advantage learning at 0.9
              (advantage_learning): every action's TD target less 0.9 times its gap to the best
  teacher-visible-cautious-huber-20-birdeye  the preset with the bird-eye view, every car drawn,
              in place of the LIDAR image (observations: camera, birdeye, state)
  teacher-visible-cautious-huber-20-balance-0.5, -balance-1  the preset with its labels' loss
              weighing each row by its label's count in the batch to the power -0.5 and -1
              (auxiliary.balance): braking rows, a few in a batch, weigh more
  teacher-visible-cautious-huber-20-stack-2  the preset on the last 2 frames of every key
              (frame_stack: 2): the traffic's motion over one step

Every DQN agent is train.py's preset for the env with the named changes: the agents from state
to aux-0.01 without the preset's teacher labels, and every agent with SB3's Huber threshold of 1
(huber_delta: 1) unless it names another; trained through
``train()`` (run folders under --output), then evaluated on 20 episodes seeded 10,000 + seed.
Every agent has the same env steps: a teacher's demonstration steps count among them.
Each agent's figures are saved as ``<output>/results/<agent>-<steps>-s<seed>.json`` when it
is done, and the Markdown table (route completion, collision rate, mean return, train steps/s,
wall time; medians over seeds; how the evaluation episodes of all seeds ended) and the plot of
every agent's learning curves cover every result saved there for the same number of steps.
So agents can run in separate processes (one per core) and the last one prints the whole table.

    python benchmarks/driving_agent.py                          # 200k steps, seed 0, all agents
    python benchmarks/driving_agent.py --steps 100k --agents state multi
    python benchmarks/driving_agent.py --steps 100k --agents    # only the table of saved results
"""

from __future__ import annotations

import csv
import json
import statistics
from collections import Counter
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import yaml
from timing import Parser

from sb3_cv_rl.cli import _timesteps
from sb3_cv_rl.envs.driving.rules_driver import RulesDriver
from sb3_cv_rl.training.demonstrations import TEACHERS
from sb3_cv_rl.training.evaluation import RandomAgent, evaluate
from sb3_cv_rl.training.plots import rolling_mean
from sb3_cv_rl.training.trainer import EVAL_SEED_OFFSET, TrainSettings, train

ENV_ID = "sb3_cv_rl/Driving-v0"
EVAL_EPISODES = 20

#: Each DQN agent: (env kwargs, --hyperparams overrides of train.py's preset). The agents up to
#: aux-0.01 are the preset without its teacher's labels (NO_TEACHER) and one change.
NO_TEACHER: dict[str, Any] = {"auxiliary": None}
AGENTS: dict[str, tuple[dict[str, Any], dict[str, Any]]] = {
    "state": ({"observations": ["state"]}, {}),
    "combined": ({}, {"policy_kwargs": {"features_extractor_class": "CombinedExtractor", "net_arch": [256]}}),
    "multi": ({}, {}),
    "book-sum": ({}, {"policy_kwargs": {"features_extractor_class": "MultiSensorExtractor",
                                        "features_extractor_kwargs": {"cnn": "book", "fusion": "sum",
                                                                      "fusion_dim": 512},
                                        "net_arch": [256]}}),
    "stacked": ({"frame_stack": 3}, {}),
    "n-step": ({}, {"n_steps": 3}),
    "n-step-10": ({}, {"n_steps": 10}),
    "crash-1000": ({"reward_weights": {"r_collision": 1000}}, {}),
    "lidar-40m": ({"obs_range": 48.0, "d_behind": 8.0}, {}),
    "dqfd": ({}, {"demonstrations": {"teacher": "rules", "steps": 20_000, "pretrain_steps": 5_000, "fraction": 0.25,
                                     "margin": 0.8},
                  "learning_starts": 1_000, "exploration_initial_eps": 0.1}),
}
#: dqfd on lidar-40m's LIDAR view: the teacher's drives teach slowing for a held intersection,
#: the longer view shows the crossing cars that tell a held intersection from a free one.
AGENTS["dqfd-lidar-40m"] = (AGENTS["lidar-40m"][0], AGENTS["dqfd"][1])
#: dqfd-lidar-40m with the teacher that reacts only to the cars its observation shows: its
#: actions follow from what the learner sees.
AGENTS["dqfd-visible-lidar-40m"] = (AGENTS["lidar-40m"][0], {
    **AGENTS["dqfd"][1], "demonstrations": {**AGENTS["dqfd"][1]["demonstrations"], "teacher": "rules-visible"}})
AGENTS = {name: (env_kwargs, {**NO_TEACHER, **hyperparams}) for name, (env_kwargs, hyperparams) in AGENTS.items()}
#: multi whose features also learn to predict whether the intersection ahead is contested
#: (AuxiliaryDQN, the simulator's label at training time only), at three weights of that loss.
AGENTS["aux"] = ({}, {"auxiliary": {"label": "intersection", "weight": 1.0}})
AGENTS["aux-0.1"] = ({}, {"auxiliary": {"label": "intersection", "weight": 0.1}})
AGENTS["aux-0.01"] = ({}, {"auxiliary": {"label": "intersection", "weight": 0.01}})
#: multi taught on its own states the action a teacher would take there (a large margin on the
#: Q-values, AuxiliaryDQN with an action label).
AGENTS["teacher-visible"] = ({}, {"auxiliary": {"label": "rules-visible-action", "weight": 1.0}})
AGENTS["teacher"] = ({}, {"auxiliary": {"label": "rules-action", "weight": 1.0}})
AGENTS["teacher-visible-lidar-40m"] = (AGENTS["lidar-40m"][0], AGENTS["teacher-visible"][1])
AGENTS["state-teacher-visible"] = (AGENTS["state"][0], AGENTS["teacher-visible"][1])
AGENTS["teacher-visible-cautious"] = ({}, {"auxiliary": {"label": "rules-visible-cautious-action", "weight": 1.0}})
AGENTS["teacher-visible-yielding"] = ({}, {"auxiliary": {"label": "rules-visible-yielding-action", "weight": 1.0}})
#: teacher-visible-cautious with its labels' loss at 3 and 10 times the weight: nearer to cloning its teacher.
AGENTS["teacher-visible-cautious-w3"] = ({}, {"auxiliary": {"label": "rules-visible-cautious-action", "weight": 3.0}})
AGENTS["teacher-visible-cautious-w10"] = ({}, {"auxiliary": {"label": "rules-visible-cautious-action",
                                                              "weight": 10.0}})
#: teacher-visible and teacher-visible-cautious with DrQ's random shift of the images in training.
SHIFTED_POLICY = {"policy_kwargs": {"features_extractor_class": "MultiSensorExtractor",
                                    "features_extractor_kwargs": {"cnn": "small", "image_shift": 4}, "net_arch": [256]}}
AGENTS["teacher-visible-shift"] = ({}, {**AGENTS["teacher-visible"][1], **SHIFTED_POLICY})
AGENTS["teacher-visible-cautious-shift"] = ({}, {**AGENTS["teacher-visible-cautious"][1], **SHIFTED_POLICY})
AGENTS["teacher-visible-cautious-drives"] = ({}, {"auxiliary": {"label": "rules-visible-cautious-action", "weight": 1.0,
                                                                  "teacher_drives": 0.5}})
#: teacher-visible and teacher-visible-cautious trained in denser traffic, evaluated in the default.
DENSE_TRAFFIC = {"train_env_kwargs": {"number_of_vehicles": 20}}
AGENTS["teacher-visible-traffic-20"] = ({}, {**AGENTS["teacher-visible"][1], **DENSE_TRAFFIC})
AGENTS["teacher-visible-cautious-traffic-20"] = ({}, {**AGENTS["teacher-visible-cautious"][1], **DENSE_TRAFFIC})
#: teacher-visible and teacher-visible-cautious with a gradient step every 2 env steps instead of 4:
#: twice the updates on the same drives.
TWICE_THE_UPDATES = {"train_freq": 2}
AGENTS["teacher-visible-x2"] = ({}, {**AGENTS["teacher-visible"][1], **TWICE_THE_UPDATES})
AGENTS["teacher-visible-cautious-x2"] = ({}, {**AGENTS["teacher-visible-cautious"][1], **TWICE_THE_UPDATES})
#: teacher-visible and teacher-visible-cautious with the map's next connector lane (the route key)
#: beside the images and the state: how far ahead the intersection is, which way it turns.
ROUTE_MAP = {"observations": ["camera", "lidar", "state", "route"]}
AGENTS["teacher-visible-route"] = (ROUTE_MAP, AGENTS["teacher-visible"][1])
AGENTS["teacher-visible-cautious-route"] = (ROUTE_MAP, AGENTS["teacher-visible-cautious"][1])
#: teacher-visible and teacher-visible-cautious with a collision costing 1000 instead of 200 in the
#: training envs' reward (the evaluations keep the env's): the TD loss then backs the labels' braking.
COSTLY_CRASH = {"train_env_kwargs": {"reward_weights": {"r_collision": 1000}}}
AGENTS["teacher-visible-crash-1000"] = ({}, {**AGENTS["teacher-visible"][1], **COSTLY_CRASH})
AGENTS["teacher-visible-cautious-crash-1000"] = ({}, {**AGENTS["teacher-visible-cautious"][1], **COSTLY_CRASH})
#: teacher-visible and teacher-visible-cautious keeping the model of the best driving score
#: (CARLA's: route completion times a collision's penalty) instead of the best mean return.
AGENTS["teacher-visible-score"] = ({}, {**AGENTS["teacher-visible"][1], "select_by": "driving_score"})
AGENTS["teacher-visible-cautious-score"] = ({}, {**AGENTS["teacher-visible-cautious"][1], "select_by": "driving_score"})
#: teacher-visible with the TD loss's Huber threshold at 20 instead of 1 (the squared error for
#: every TD error the run sees), so a collision's large TD error pulls harder than a small one,
#: and the same with a collision costing 1000 instead of 200 in training, a penalty that now
#: reaches the learner; and both with the cautious teacher's labels.
WIDE_HUBER = {"huber_delta": 20.0}
AGENTS["teacher-visible-huber-20"] = ({}, {**AGENTS["teacher-visible"][1], **WIDE_HUBER})
AGENTS["teacher-visible-huber-20-crash-1000"] = ({}, {**AGENTS["teacher-visible"][1], **WIDE_HUBER, **COSTLY_CRASH})
AGENTS["teacher-visible-cautious-huber-20"] = ({}, {**AGENTS["teacher-visible-cautious"][1], **WIDE_HUBER})
AGENTS["teacher-visible-cautious-huber-20-crash-1000"] = ({}, {**AGENTS["teacher-visible-cautious"][1], **WIDE_HUBER,
                                                              **COSTLY_CRASH})
#: The preset between SB3's threshold and its own, and the preset remembering every step.
AGENTS["teacher-visible-cautious-huber-5"] = ({}, {**AGENTS["teacher-visible-cautious"][1], "huber_delta": 5.0})
AGENTS["teacher-visible-cautious-huber-20-buffer-200k"] = ({}, {**AGENTS["teacher-visible-cautious-huber-20"][1],
                                                               "buffer_size": 200_000})
for final_eps in (0, 0.05):
    AGENTS[f"teacher-visible-cautious-huber-20-eps-{final_eps}"] = (
        {}, {**AGENTS["teacher-visible-cautious-huber-20"][1], "exploration_final_eps": float(final_eps)})
CAUTIOUS_LABELS = AGENTS["teacher-visible-cautious"][1]["auxiliary"]
AGENTS["teacher-visible-cautious-huber-20-w3"] = ({}, {**AGENTS["teacher-visible-cautious-huber-20"][1],
                                                      "auxiliary": {**CAUTIOUS_LABELS, "weight": 3.0}})
AGENTS["teacher-visible-cautious-huber-20-margin-2"] = ({}, {**AGENTS["teacher-visible-cautious-huber-20"][1],
                                                            "auxiliary": {**CAUTIOUS_LABELS, "margin": 2.0}})
#: The preset deciding every 2 or 4 steps of dt instead of every one (the env's action_repeat):
#: holding an action for 0.1 s changes a Q-value little, so braking's gain over going is small
#: beside the Q-function's errors; over 0.2 or 0.4 s it grows. The same 200,000 steps of dt
#: (run_agent divides --steps by the repeat), the same gradient steps (train_freq) and the
#: preset's schedules in seconds of driving (learning starts, target updates, the buffer's
#: span, evaluations).
for repeat in (2, 4):
    AGENTS[f"teacher-visible-cautious-huber-20-repeat-{repeat}"] = ({"action_repeat": repeat}, {
        **AGENTS["teacher-visible-cautious-huber-20"][1], "train_freq": 4 // repeat,
        "learning_starts": 5_000 // repeat, "target_update_interval": 2_000 // repeat,
        "buffer_size": 100_000 // repeat, "eval_every": 10_000 // repeat, "checkpoint_every": 20_000 // repeat})
#: The preset with advantage learning (Bellemare et al. 2016): every action's TD target less 0.9
#: times its gap to the best one, which widens the gaps between actions whose values differ
#: little, such as braking and holding the speed for one step, at the env's own 0.1 s steps.
AGENTS["teacher-visible-cautious-huber-20-al-0.9"] = ({}, {**AGENTS["teacher-visible-cautious-huber-20"][1],
                                                          "advantage_learning": 0.9})
#: The preset with the bird-eye view in place of the LIDAR image: the same square, every car
#: drawn as a green box (what the simulator knows), where the LIDAR shows a car as the few points
#: its rays hit, among the buildings'. Not a sensor a car has: it measures how much of the
#: students' gap is seeing the cars in the LIDAR image.
AGENTS["teacher-visible-cautious-huber-20-birdeye"] = ({"observations": ["camera", "birdeye", "state"]},
                                                       AGENTS["teacher-visible-cautious-huber-20"][1])
#: The preset with its labels' loss weighing a batch's labels alike rather than its rows
#: (auxiliary.balance 0.5 and 1): the teacher brakes on a few rows of each batch, and holds the
#: speed or accelerates on most; at 1 each action the batch labels counts alike.
for balance in (0.5, 1):
    AGENTS[f"teacher-visible-cautious-huber-20-balance-{balance}"] = ({}, {
        **AGENTS["teacher-visible-cautious-huber-20"][1], "auxiliary": {**CAUTIOUS_LABELS, "balance": float(balance)}})
#: The preset on the last 2 frames of every key (frame_stack 2): the cars' motion over 0.1 s,
#: which the cautious teacher's test of a contested intersection reads and one frame does not show.
AGENTS["teacher-visible-cautious-huber-20-stack-2"] = ({"frame_stack": 2},
                                                       AGENTS["teacher-visible-cautious-huber-20"][1])
#: The preset's threshold is 20; every agent that names no threshold keeps SB3's 1.
AGENTS = {name: (env_kwargs, {"huber_delta": 1.0, **hyperparams}) for name, (env_kwargs, hyperparams) in AGENTS.items()}
DRIVERS = ["random", *TEACHERS, "cruise"]  # no training: random actions, the teachers, the lane keeper
NAMES = [*DRIVERS, *AGENTS]

def run_agent(name: str, seed: int, steps: int, output: Path) -> dict[str, Any]:
    """Train (unless random) and evaluate one agent; its summary, plus its run folder."""
    if name in DRIVERS:
        env = gym.make(ENV_ID)
        env.action_space.seed(seed)
        agent: Any = RandomAgent(env.action_space)
        if name in TEACHERS:
            agent = TEACHERS[name]()(env)
        elif name == "cruise":
            agent = RulesDriver(env, intersections=False)
        result = evaluate(agent, env, EVAL_EPISODES, seed=seed + EVAL_SEED_OFFSET)
        return {**result.summary(), "wall_time_s": None, "total_timesteps": 0, "run_dir": None}
    env_kwargs, hyperparams = AGENTS[name]
    demo_steps = hyperparams.get("demonstrations", {}).get("steps", 0)
    repeat = env_kwargs.get("action_repeat", 1)  # every agent drives the same time: steps of dt
    summary = train(TrainSettings(env_id=ENV_ID, seed=seed, timesteps=(steps - demo_steps) // repeat,
                                  eval_episodes=EVAL_EPISODES,
                                  output=str(output / name), env_kwargs=env_kwargs, hyperparams=hyperparams,
                                  device="cpu", progress=False))
    return summary


def read_progress(run_dir: str) -> dict[str, np.ndarray]:
    """A run's training episodes, their timesteps in steps of dt (the env's steps times its action_repeat)."""
    with open(Path(run_dir) / "progress.csv") as handle:
        rows = list(csv.DictReader(handle))
    config = yaml.safe_load((Path(run_dir) / "config.yaml").read_text())
    repeat = (config.get("env_kwargs") or {}).get("action_repeat", 1)
    progress = {key: np.array([float(row[key]) for row in rows]) for key in ("timesteps", "return",
                                                                            "route_completion", "collision")}
    progress["timesteps"] *= repeat
    return progress


def plot(curves: dict[str, list[dict[str, np.ndarray]]], path: Path, steps: int) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(3, 1, figsize=(8, 9), sharex=True)
    for (name, runs), colour in zip(curves.items(), plt.rcParams["axes.prop_cycle"].by_key()["color"], strict=False):
        for index, progress in enumerate(runs):
            window = max(1, min(50, len(progress["return"]) // 10))
            for axis, key in zip(axes, ("return", "route_completion", "collision"), strict=True):
                axis.plot(progress["timesteps"], rolling_mean(progress[key], window), color=colour,
                          label=name if index == 0 else None, linewidth=1.8)
    for axis, label in zip(axes, ("episode return", "route completion", "collision rate"), strict=True):
        axis.set_ylabel(label)
        axis.grid(alpha=0.3)
    axes[1].set_ylim(-0.02, 1.02)
    axes[2].set_ylim(-0.02, 1.02)
    axes[0].legend(loc="best")
    axes[0].set_title(f"{ENV_ID}: training episodes, rolling means (50 episodes), {steps:,} steps")
    axes[-1].set_xlabel("timesteps")
    figure.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=100)
    plt.close(figure)


def fmt(values: list[float | None], spec: str) -> str:
    present = [v for v in values if v is not None]
    if not present:
        return "–"
    text = format(statistics.median(present), spec)
    return text if len(present) == 1 else f"{text} [{format(min(present), spec)}–{format(max(present), spec)}]"


def ends_text(runs: list[dict[str, Any]]) -> str:
    """How the evaluation episodes of all seeds ended, e.g. ``vehicle 12, success 5, out of lane 3``."""
    counts: Counter[str] = Counter()
    for run in runs:
        for end, count in run.get("episode_ends", {}).items():
            counts[end.removeprefix("collision: ").replace("terminated", "out of lane")] += count
    return ", ".join(f"{end} {n}" for end, n in counts.most_common()) or "–"


def main() -> None:
    parser = Parser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=_timesteps, default=200_000, help="training steps per agent (default 200k)")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0], help="training seeds (default 0)")
    parser.add_argument("--agents", nargs="*", choices=NAMES, default=NAMES,
                        help="agents to run (default all; none: only print the saved results)")
    parser.add_argument("--output", type=Path, default=Path("runs/driving_agent"), help="root of the run folders")
    parser.add_argument("--plot", type=Path, default=Path("docs/driving_agents.png"), help="where the plot goes")
    args = parser.parse_args()

    saved = args.output / "results"
    saved.mkdir(parents=True, exist_ok=True)
    for seed in args.seeds:  # one seed of every agent before the next seed: a busy stretch hits one of each
        for name in args.agents:
            summary = run_agent(name, seed, args.steps, args.output)
            (saved / f"{name}-{args.steps}-s{seed}.json").write_text(json.dumps({**summary, "seed": seed}))
    results: dict[str, list[dict[str, Any]]] = {}
    for name in NAMES:
        for path in sorted(saved.glob(f"{name}-{args.steps}-s*.json")):
            results.setdefault(name, []).append(json.loads(path.read_text()))
    if not results:
        raise SystemExit(f"no saved results for {args.steps} steps under {saved}")
    seeds = sorted({s["seed"] for runs in results.values() for s in runs})
    curves = {name: [read_progress(s["run_dir"]) for s in runs] for name, runs in results.items()
              if runs[0]["run_dir"] is not None}
    if curves:
        plot(curves, args.plot, args.steps)

    print(f"{ENV_ID}, {args.steps:,} training steps, seeds {seeds}, {EVAL_EPISODES} deterministic "
          f"evaluation episodes seeded 10,000 + seed; medians over seeds [min–max]\n")
    print("| agent | route completion | collision rate | mean return | train steps/s | wall time (s) | episode ends |")
    print("| --- | ---: | ---: | ---: | ---: | ---: | --- |")
    for name, runs in results.items():
        speeds = [(s["total_timesteps"] + (s.get("demonstrations") or {}).get("steps", 0)) / s["wall_time_s"]
                  if s["wall_time_s"] else None for s in runs]
        print(f"| {name} | {fmt([s['route_completion'] for s in runs], '.3f')} | "
              f"{fmt([s['collision_rate'] for s in runs], '.2f')} | {fmt([s['mean_return'] for s in runs], '.0f')} | "
              f"{fmt(speeds, '.0f')} | {fmt([s['wall_time_s'] for s in runs], '.0f')} | {ends_text(runs)} |")
    if curves:
        print(f"\nlearning curves: {args.plot}")


if __name__ == "__main__":
    main()
