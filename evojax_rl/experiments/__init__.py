"""The paper's studies as commands: `evojax-rl experiment NAME`."""

from evojax_rl.experiments.studies import STUDIES, Study

__all__ = ["STUDIES", "Study"]
