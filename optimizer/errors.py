"""The optimizer's errors: each is one line naming what is wrong, and carries the exit code
``python -m optimizer`` ends with (:data:`EXIT_CODES`, documented in ``docs/optimizer.md``).

Library callers catch the class they care about; :class:`OptimizerError` catches them all.
"""
from __future__ import annotations

from pathlib import Path


class OptimizerError(Exception):
    """Any error the optimizer reports as one line."""
    #: What ``python -m optimizer`` exits with after printing the error.
    exit_code = 1


class ConfigError(OptimizerError, ValueError):
    """A configuration value, a command-line flag or an argument is missing, unknown or out
    of range: nothing ran."""
    exit_code = 2


class DataFileError(ConfigError):
    """A file the configuration names cannot be used (missing, not a regular file, too big,
    changed)."""


class PlantError(OptimizerError, ValueError):
    """The FMU cannot serve the configuration: a design variable, parameter or measure it
    does not have, a value it refuses, or an FMU that cannot be loaded."""
    exit_code = 2


class RunFolderError(OptimizerError, ValueError):
    """A run folder cannot be used: locked by another process, damaged, or not a run folder."""
    exit_code = 3


class CampaignFailed(OptimizerError):
    """The study cannot produce a result (every evaluation of its first batch failed, or a
    final simulation failed for the machine's reasons); the run folder stays resumable."""
    exit_code = 4


class ExecutorLost(OptimizerError, RuntimeError):
    """The executor cannot evaluate a batch at all (e.g. a Dask cluster lost every worker
    holding a chunk, round after round); the committed batches stay resumable."""
    exit_code = 1


class RunFolderFull(OptimizerError, OSError):
    """Writing the run folder failed (a full disk, a folder gone read-only); what was
    committed before stays resumable."""
    exit_code = 1

    def __init__(self, run_dir: Path, error: OSError):
        what = f"{Path(error.filename).name}: " if error.filename else ""
        super().__init__(error.errno, f"run folder {run_dir}: {what}"
                         f"{error.strerror or error}; the committed batches stay resumable: "
                         f"python -m optimizer resume {run_dir}")
        self.run_dir = run_dir


class CampaignInterrupted(OptimizerError):
    """Ctrl-C, after the last complete batch was saved."""
    exit_code = 130

    def __init__(self, run_dir: Path, iteration: int | None):
        done = ("while the results were written (the search is complete)" if iteration is None
                else f"after iteration {iteration}" if iteration >= 0
                else "before the first iteration completed")
        super().__init__(f"interrupted {done}; continue with: python -m optimizer resume "
                         f"{run_dir}")
        self.run_dir = run_dir


#: Exit codes of ``python -m optimizer``: 0 done; the rest by the error that ended it.
EXIT_CODES = {
    0: "done (simulate: the simulation succeeded)",
    1: "the run failed while running: the executor was lost, the run folder could not be "
       "written (the committed batches stay resumable), or simulate's simulation failed",
    2: "refused input: a configuration value, flag or argument (ConfigError, DataFileError), "
       "or a configuration the FMU cannot serve (PlantError); nothing ran",
    3: "the run folder cannot be used: in use by another process, damaged, or not a run "
       "folder (RunFolderError)",
    4: "the study cannot produce a result: every evaluation of its first batch failed, or a "
       "final simulation failed for the machine's reasons (CampaignFailed)",
    130: "interrupted (Ctrl-C); a started run stays resumable",
}
