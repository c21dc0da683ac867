"""PSO campaign orchestrator for FMU plants (the paper's study is the default).

Python API::

    from optimizer import load_config, paper_config, run_campaign
    cfg = paper_config().with_overrides(seed=3, iterations=20)
    result = run_campaign(cfg)          # CampaignResult: best, baseline, references, history
    result.best.objective, result.best.design
"""
from .campaign import CampaignResult, CampaignInterrupted, DesignResult
from .campaign import resume as resume_campaign
from .campaign import run as run_campaign
from .config import CampaignConfig, ConfigError
from .config import load as load_config
from .config import paper as paper_config
from .halfcar import paper_objective
from .objective import Objective
from .pso import ParticleSwarm, PSOSettings

__all__ = ["CampaignConfig", "CampaignInterrupted", "CampaignResult", "ConfigError",
           "DesignResult", "Objective", "ParticleSwarm", "PSOSettings", "load_config",
           "paper_config", "paper_objective", "resume_campaign", "run_campaign"]
