"""What a training run needs around SB3's ``learn``: a tqdm progress bar, a wall-time
limit, a stop request (SB3 callbacks), the model saved by replacement, and the
process-wide state (torch's thread count, the global random generators) restored when the
run ends."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from heatmon_env.atomic import replacing

from .obs_normalization import OBS_NORMALIZATION, ObsNormalization

__all__ = ["process_state", "progress_callback", "save_model", "save_outputs",
           "stop_callback", "time_limit_callback"]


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


def stop_callback(stop: Callable[[], bool] | None):
    """End learning at the end of the current step once ``stop()`` returns True (the
    CLI's Ctrl-C / SIGTERM flag; None: never). ``stopped`` says whether it did;
    ``completed`` counts the env steps of the rollouts the model was updated on, also when
    a KeyboardInterrupt ends ``learn`` (for ``train_config.json``)."""
    from stable_baselines3.common.callbacks import BaseCallback

    class Stop(BaseCallback):
        stopped = False
        completed = 0

        def _on_rollout_start(self) -> None:
            self.completed = self.model.num_timesteps

        def _on_step(self) -> bool:
            if stop is not None and stop():
                self.stopped = True
            return not self.stopped

    return Stop()


def save_model(model: Any, path: str | Path) -> Path:
    """``model.save(path)`` by replacement (:func:`heatmon_env.atomic.replacing`): a
    reader never sees half a zip, and a link planted at ``path`` is not written through."""
    with replacing(path) as tmp:
        model.save(tmp)
    return Path(path)


def save_outputs(model: Any, venv: Any, out: Path, log_dir: Path, *, keep: str,
                 norm_obs: bool) -> None:
    """The model (and its normalisation) into ``out``, each file by replacement; with
    ``keep="best"`` the last model goes to ``log_dir/last`` and the best one to ``out``."""
    last = out if keep == "last" else log_dir / "last"
    last.mkdir(parents=True, exist_ok=True)
    save_model(model, last / "model.zip")
    with replacing(last / "vecnormalize.pkl") as tmp:  # for resuming training (a pickle)
        venv.save(str(tmp))
    if norm_obs:  # VecNormalize keeps no observation statistics otherwise
        ObsNormalization.from_vecnormalize(venv).save(last / OBS_NORMALIZATION)
    if keep == "best":
        import shutil

        for name in ("model.zip", OBS_NORMALIZATION):
            if (log_dir / "best" / name).exists():
                with replacing(out / name) as tmp:
                    shutil.copyfile(log_dir / "best" / name, tmp)
        (out / "vecnormalize.pkl").unlink(missing_ok=True)  # not the kept model's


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


def save_curve(fig: Any, path: str | Path) -> Path:
    """Write a training curve's figure to ``path`` atomically (tight layout, 120 dpi) and
    close it, so a long training keeps no figure open."""
    import matplotlib.pyplot as plt

    try:
        fig.tight_layout()
        with replacing(path) as tmp:
            fig.savefig(tmp, dpi=120)
    finally:
        plt.close(fig)
    return Path(path)
