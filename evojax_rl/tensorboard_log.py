"""Optional TensorBoard logging of a run (`evojax-rl run --tensorboard`), through tensorboardX (the `tensorboard`
extra): one scalar per log column and generation, so `tensorboard --logdir RUN/tensorboard` shows a run as it goes.
"""

from __future__ import annotations

from pathlib import Path

# The log columns shown, under TensorBoard tags that group them into panels.
TAGS = {"best": "fitness/best", "mean": "fitness/mean", "std": "fitness/std", "mutation_rate": "rates/mutation_rate",
        "mutation_sigma": "rates/mutation_sigma", "immigrant_p": "rates/immigrant_p",
        "frontier_weight": "rates/frontier_weight"}


def writer_class():
    """tensorboardX's `SummaryWriter`; ValueError naming the extra when it is not installed."""
    try:
        from tensorboardX import SummaryWriter
    except ImportError:
        raise ValueError("--tensorboard: needs tensorboardX; install it with pip install \"evojax-rl[tensorboard]\" "
                         "(or pip install tensorboardX)") from None
    return SummaryWriter


class TensorBoardLog:
    """A `progress_fn` writing each generation's metrics; `first_generation` > 0 (a resumed run) drops the events
    a killed process wrote from that generation on, so every step appears once."""

    def __init__(self, folder: Path, first_generation: int = 0):
        self._writer = writer_class()(logdir=str(folder), purge_step=first_generation or None)
        self._env_steps = 0

    def __call__(self, generation: int, metrics: dict[str, float]) -> None:
        for column, tag in TAGS.items():
            self._writer.add_scalar(tag, metrics[column], generation)
        self._writer.add_scalar("env_steps/real_per_generation", metrics["real_steps"], generation)
        self._writer.flush()

    def close(self) -> None:
        """Flushes and closes the event file."""
        self._writer.close()
