"""What a training run needs around SB3's ``learn``: a tqdm progress bar, a wall-time
limit (both SB3 callbacks), and the process-wide state (torch's thread count, the global
random generators) restored when the run ends."""

from __future__ import annotations

import time
from collections.abc import Iterator
from contextlib import contextmanager

__all__ = ["process_state", "progress_callback", "time_limit_callback"]


def progress_callback(total: int):
    """A tqdm progress bar over env steps (SB3's own bar needs ``rich``)."""
    from stable_baselines3.common.callbacks import BaseCallback
    from tqdm.auto import tqdm

    class TqdmCallback(BaseCallback):
        def _on_training_start(self) -> None:
            self.bar = tqdm(total=total, unit="step", desc="train", dynamic_ncols=True,
                            mininterval=2.0)

        def _on_step(self) -> bool:
            self.bar.update(self.training_env.num_envs)
            return True

        def _on_training_end(self) -> None:
            self.bar.close()

    return TqdmCallback()


def time_limit_callback(seconds: float):
    """Stop learning (at the end of the current step) after ``seconds`` of wall time."""
    from stable_baselines3.common.callbacks import BaseCallback

    class TimeLimit(BaseCallback):
        """``completed``: env steps of the rollouts the model was updated on."""

        def _on_training_start(self) -> None:
            self.t0 = time.perf_counter()
            self.completed = 0

        def _on_rollout_start(self) -> None:
            self.completed = self.model.num_timesteps

        def _on_step(self) -> bool:
            return time.perf_counter() - self.t0 < seconds

    return TimeLimit()


@contextmanager
def process_state(torch_threads: int) -> Iterator[None]:
    """Set torch's thread count for training; restore it and the global RNGs afterwards.

    Both are process-wide: SB3 seeds Python's, NumPy's and torch's global generators
    when a model is made with a seed, and torch's thread count holds for every thread.
    """
    import random

    import numpy as np
    import torch

    threads = torch.get_num_threads()
    states = random.getstate(), np.random.get_state(), torch.get_rng_state()
    torch.set_num_threads(int(torch_threads))
    try:
        yield
    finally:
        torch.set_num_threads(threads)
        random.setstate(states[0])
        np.random.set_state(states[1])
        torch.set_rng_state(states[2])
