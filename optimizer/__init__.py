"""PSO campaign orchestrator for FMU plants (the paper's study is the default).

Python API::

    from optimizer import load_config, paper_config, run_campaign
    cfg = paper_config().with_overrides(seed=3, iterations=20)
    result = run_campaign(cfg)          # CampaignResult: best, baseline, references, history
    result.best.objective, result.best.design
"""
from __future__ import annotations

import importlib

# The public names, resolved on first use (PEP 562): importing the package stays cheap, and
# ``python -m optimizer`` loads the modules inside its own Ctrl-C guard (a Ctrl-C while they
# load then ends with one line, not a traceback).
_EXPORTS = {
    "CampaignResult": ("campaign", "CampaignResult"),
    "CampaignInterrupted": ("campaign", "CampaignInterrupted"),
    "Trial": ("trial", "Trial"),
    "TrialState": ("trial", "TrialState"),
    "resume_campaign": ("campaign", "resume"),
    "run_campaign": ("campaign", "run"),
    "simulate": ("campaign", "simulate"),
    "CampaignConfig": ("config", "CampaignConfig"),
    "ConfigError": ("config", "ConfigError"),
    "load_config": ("config", "load"),
    "paper_config": ("config", "paper"),
    "study_config": ("config", "named"),
    "paper_objective": ("default_fmu", "paper_objective"),
    "Objective": ("objective", "Objective"),
    "ParticleSwarm": ("pso", "ParticleSwarm"),
    "PSOSettings": ("pso", "PSOSettings"),
}


def __getattr__(name: str):
    if name in _EXPORTS:
        module, attr = _EXPORTS[name]
        value = getattr(importlib.import_module(f".{module}", __name__), attr)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = ["CampaignConfig", "CampaignInterrupted", "CampaignResult", "ConfigError",
           "Objective", "ParticleSwarm", "PSOSettings", "Trial", "TrialState", "load_config",
           "paper_config", "paper_objective", "resume_campaign", "run_campaign", "simulate",
           "study_config"]
