"""Methods: named bundles of generation settings (``AttemptOptions``). A new method is a new entry here.

``autotrialgen`` is the paper's method as we build it: weighted manipulability selection for every
subtask, object-centric skills, ruckig-timed transitions with a retreat, our IK executor, and a
discriminator check after every subtask.

``mimicgen`` is MimicGen as its code does it (NVlabs/mimicgen at 72bd767):

==================  ==========================================  ===================================================
setting             value                                       MimicGen's source and default
==================  ==========================================  ===================================================
strategy            random                                      ``datagen/selection_strategy.py``, ``RandomStrategy``
                                                                (the task configs' default ``selection_strategy``)
select_per_subtask  False (one source demo for every subtask)   ``DataGenerator.generate``
                                                                (``select_src_per_subtask=False``);
                                                                ``configs/config.py``: False (True only in its
                                                                Stack, StackThree and PickPlace experiment configs)
segments            contiguous, approach motion included        ``DataGenerator.generate``: ``eef_pose[start:end]``
term_offset         (10, 20) steps on every non-final end       ``configs/robosuite.py``: ``subtask_term_offset_range``
                                                                (10, 20) for most tasks, (5, 10) for some, None last
transition          interpolate, from the last target pose      ``WaypointTrajectory.merge``;
                                                                ``interpolate_from_last_target_pose=True``
interpolation_steps 5                                           ``num_interpolation_steps=5``
fixed_steps         0                                           ``num_fixed_steps=0``
action_noise        0.05 (normalized), segments only            ``action_noise=0.05``,
                                                                ``apply_noise_during_interpolation=False``
executor            clipped_delta (0.05 m, 0.5 rad per step)    ``env_interfaces/robosuite.py``,
                                                                ``target_pose_to_action``
checks              none: every segment runs to its end         ``DataGenerator.generate`` (success at any step)
==================  ==========================================  ===================================================

Both keep the same scene randomization and the same hold after the last subtask
(``attempt.SUCCESS_BUDGET_STEPS``). Every setting is also its own ``atg generate`` flag, so the
parts mix (``atg ablation`` runs the 2 x 2 of selection x pipeline).
"""

from __future__ import annotations

from dataclasses import fields, replace
from typing import Any

from atg_maniskill.generate.config import AttemptOptions, Method

METHODS: dict[Method, AttemptOptions] = {
    "autotrialgen": AttemptOptions(),
    "mimicgen": AttemptOptions(
        strategy="random",
        select_per_subtask=False,
        segments="contiguous",
        term_offset=(10, 20),
        transition="interpolate",
        interpolation_steps=5,
        fixed_steps=0,
        action_noise=0.05,
        executor="clipped_delta",
        checks=False,
    ),
}
SELECTION_SETTINGS = ("strategy", "select_per_subtask", "weights")
"""What ``atg ablation`` calls selection; every other setting is the pipeline."""


def method_options(method: str, **overrides: Any) -> AttemptOptions:
    """The method's settings with ``overrides`` (those that are not None) in their place."""
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r}; use one of {', '.join(METHODS)}")
    known = {f.name for f in fields(AttemptOptions)}
    unknown = set(overrides) - known
    if unknown:
        raise ValueError(f"unknown generation settings {', '.join(sorted(unknown))}")
    return replace(METHODS[method], **{k: v for k, v in overrides.items() if v is not None})


def mixed(selection_from: str, pipeline_from: str) -> AttemptOptions:
    """One cell of the ablation: ``selection_from``'s selection settings, ``pipeline_from``'s others."""
    selection = METHODS[selection_from]
    return replace(METHODS[pipeline_from], **{name: getattr(selection, name) for name in SELECTION_SETTINGS})
