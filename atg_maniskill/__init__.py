"""AutoTrialGen as a ManiSkill3 task pack. Importing it registers the ``ATG-*`` environments with
Gymnasium; ManiSkill, SAPIEN and the ``ur10_robotiq`` agent load at the first ``gym.make`` of one
(or with ``load_envs()``), so that importing the package stays cheap (``envs/registration.py``)."""

from atg_maniskill.envs.registration import load_envs, register_lazily

register_lazily()

__all__ = ["load_envs"]
__version__ = "0.1.0"
