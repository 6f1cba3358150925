"""SB3 building blocks for Dict observations: the multi-sensor features extractor, its CNN
branches, replay buffers that store each observation once, and DQN variants (Double DQN,
DQfD: learning from a teacher's demonstrations, AuxiliaryDQN: features that also predict a
label of the simulator's)."""

from sb3_cv_rl.policies.auxiliary import AuxiliaryDQN
from sb3_cv_rl.policies.cnn import CNN_BODIES, book_cnn, nature_cnn, small_cnn
from sb3_cv_rl.policies.double_dqn import DoubleDQN
from sb3_cv_rl.policies.dqfd import DQfD
from sb3_cv_rl.policies.extractor import ImageExtractor, MultiSensorExtractor
from sb3_cv_rl.policies.replay_buffer import (
    LabelledSamples,
    LeanDictReplayBuffer,
    LeanReplayBuffer,
    replay_memory_bytes,
)

__all__ = [
    "CNN_BODIES",
    "AuxiliaryDQN",
    "DQfD",
    "DoubleDQN",
    "ImageExtractor",
    "LabelledSamples",
    "LeanDictReplayBuffer",
    "LeanReplayBuffer",
    "MultiSensorExtractor",
    "book_cnn",
    "nature_cnn",
    "replay_memory_bytes",
    "small_cnn",
]
