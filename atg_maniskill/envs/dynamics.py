"""Randomized object dynamics (friction and mass within the spec's ranges): per episode on the CPU, per
env at scene build on the GPU, where PhysX fixes them once the simulation starts."""

from __future__ import annotations

import numpy as np
import sapien
import torch


class RandomizedDynamics:
    """Mixin of ``TableTopEnv`` (needs its ``task_spec``, ``objects``, ``randomize_dynamics``,
    ``dynamics``, ``_nominal_mass`` and ``_movable_objects``, and ManiSkill's batched episode RNG)."""

    def _randomizable_bodies(self):
        """(name, spec, actor) of every dynamic actor whose spec gives friction or mass ranges."""
        for name in self._movable_objects():
            o = self.task_spec.objects[name]
            if o.friction or o.mass_scale:
                yield name, o, self.objects[name]

    def _apply_dynamics(self, name: str, body, values: dict[str, float]) -> None:
        """Set one simulator body's mass (``mass_scale`` times the nominal) and friction."""
        if name not in self._nominal_mass:  # every build of the object (any env, any rebuild) has the same
            self._nominal_mass[name] = (body.mass, np.array(body.inertia))
        mass, inertia = self._nominal_mass[name]
        scale = values.get("mass_scale", 1.0)
        body.mass, body.inertia = mass * scale, inertia * scale
        if "friction" in values:
            f = values["friction"]
            for shape in body.get_collision_shapes():
                shape.set_physical_material(sapien.physx.PhysxMaterial(f, f, 0.0))

    def _draw_dynamics_per_env(self) -> None:
        """GPU simulation: PhysX fixes masses and materials once the GPU simulation starts, so each
        parallel env's body gets its own draw while the scene is built (at every reconfiguration),
        from ManiSkill's batched episode RNG (so the draw per env does not depend on ``num_envs``).
        ``self.dynamics`` then holds one value per env."""
        self.dynamics = {}
        for name, o, obj in self._randomizable_bodies():
            values = {
                key: self._batched_episode_rng.uniform(bounds[0], bounds[1])
                for key, bounds in (("friction", o.friction), ("mass_scale", o.mass_scale))
                if bounds
            }
            for i, body in enumerate(obj._bodies):
                self._apply_dynamics(name, body, {key: float(v[i]) for key, v in values.items()})
            self.dynamics[name] = {key: [float(x) for x in v] for key, v in values.items()}

    def _set_dynamics(self, env_idx: torch.Tensor, given: dict | None) -> None:
        """CPU simulation: per-episode friction and mass of the objects whose spec gives ranges, or
        those given in the reset options. (On the GPU they are drawn per env at reconfiguration.)"""
        if self.gpu_sim_enabled:
            if given:
                raise ValueError(
                    "reset option 'dynamics' needs the CPU simulator (physx_cpu); on the GPU, "
                    "randomize_dynamics=True draws them per env when the scene is built"
                )
            return
        if not self.randomize_dynamics and not given:
            return
        given = given or {}
        self.dynamics = {}
        for name in self._movable_objects():
            o = self.task_spec.objects[name]
            values = dict(given.get(name, {}))
            if self.randomize_dynamics:  # torch's generator: reset(seed) makes it reproducible
                for key, bounds in (("friction", o.friction), ("mass_scale", o.mass_scale)):
                    if bounds and key not in values:
                        values[key] = float(bounds[0] + (bounds[1] - bounds[0]) * torch.rand(()))
            self._apply_dynamics(name, self.objects[name]._bodies[0], values)  # CPU simulation: one sub-scene
            self.dynamics[name] = values
