"""Training runs: presets, env building, learners, evaluation, plots, videos, run folders."""
