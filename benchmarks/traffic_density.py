"""How often a driver of sb3_cv_rl/Driving-v0 meets a contested intersection, by the number of
traffic cars: the share of its steps that the simulator labels contested (``IntersectionLabel``:
a traffic car holds a conflicting connector, or will ask for one before the ego could be on
its own), with its route completion and collisions. It says what a training env with more
traffic (``train_env_kwargs={number_of_vehicles: N}``) gives a student to learn from, and what
the task then asks of its teacher.

    python benchmarks/traffic_density.py                                   # 10, 15, 20, 30 cars
    python benchmarks/traffic_density.py --vehicles 10 20 --driver rules-visible --episodes 10
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
from driving_agent import ENV_ID
from timing import Parser, positive_int

from sb3_cv_rl.envs.driving.labels import IntersectionLabel
from sb3_cv_rl.training.demonstrations import TEACHERS
from sb3_cv_rl.training.evaluation import evaluate

CONTESTED = 2  # IntersectionLabel's class of a contested intersection ahead


class ContestedSteps(gym.Wrapper):
    """Counts the steps, and those whose intersection label is contested."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.steps = self.contested = 0

    def step(self, action: Any):
        result = self.env.step(action)
        self.steps += 1
        self.contested += int(result[4]["intersection"] == CONTESTED)
        return result


def main() -> None:
    parser = Parser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--vehicles", type=positive_int, nargs="+", default=[10, 15, 20, 30],
                        help="traffic cars (the env's number_of_vehicles; its default is 10)")
    parser.add_argument("--driver", choices=sorted(TEACHERS), default="rules-visible-cautious")
    parser.add_argument("--episodes", type=positive_int, default=20)
    parser.add_argument("--seed", type=int, default=50_000, help="the first episode's seed")
    args = parser.parse_args()
    print(f"{args.driver}, {args.episodes} episodes from seed {args.seed}\n")
    print("| traffic cars | steps | contested share | contested steps per episode | route completion | collisions |")
    print("| ---: | ---: | ---: | ---: | ---: | ---: |")
    for vehicles in args.vehicles:
        env = ContestedSteps(IntersectionLabel(gym.make(ENV_ID, number_of_vehicles=vehicles)))
        result = evaluate(TEACHERS[args.driver]()(env), env, args.episodes, seed=args.seed).summary()
        print(f"| {vehicles} | {env.steps:,} | {env.contested / env.steps:.3f} | {env.contested / args.episodes:.0f} | "
              f"{result['route_completion']:.3f} | {result['collision_rate']:.2f} |", flush=True)
        env.close()


if __name__ == "__main__":
    main()
