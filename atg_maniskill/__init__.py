"""AutoTrialGen as a ManiSkill3 task pack: importing it registers the ``ur10_robotiq`` agent and the
``ATG-*`` environments with ManiSkill and Gymnasium."""

from atg_maniskill import agents, envs  # noqa: F401  (registration side effects)

__version__ = "0.1.0"
