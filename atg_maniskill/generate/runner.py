"""`atg generate`: run attempts until ``num`` successes, resumably, on local workers or Ray."""

from __future__ import annotations

import json
import time
from dataclasses import asdict, replace
from pathlib import Path

from tqdm import tqdm

from atg_maniskill.demos.collect import demo_env_kwargs
from atg_maniskill.envs.spec import load_spec
from atg_maniskill.generate.attempt import check_library
from atg_maniskill.generate.config import AttemptOptions, GenerateConfig, Weights
from atg_maniskill.generate.methods import method_options
from atg_maniskill.generate.skills import load_library
from atg_maniskill.generate.store import RunStore, read_adoption, run_stats, settle
from atg_maniskill.generate.workers import Backend, RayPool, local_pool
from atg_maniskill.inputs import UsageError, cap_workers, check_seed_range, output_folder


def _backend(cfg: GenerateConfig, library, options: AttemptOptions) -> Backend:
    if cfg.ray_address:
        return RayPool(cfg.ray_address, cfg.workers, cfg.task, library, options)
    return local_pool(cfg.workers, cfg.task, library, options)


def generation_options(cfg: GenerateConfig) -> AttemptOptions:
    """The method's settings with the ones given on the command line in their place."""
    return method_options(
        cfg.method,
        strategy=cfg.strategy,
        select_per_subtask=cfg.select_per_subtask,
        weights=Weights(cfg.lambda_manip, cfg.lambda_prox, cfg.alpha, cfg.beta, cfg.manip_penalty),
        segments=cfg.segments,
        term_offset=cfg.term_offset,
        transition=cfg.transition,
        interpolation_steps=cfg.interpolation_steps,
        fixed_steps=cfg.fixed_steps,
        action_noise=cfg.action_noise,
        noise_in_transitions=cfg.noise_in_transitions,
        noise_in_segments=cfg.noise_in_segments,
        executor=cfg.executor,
        checks=cfg.checks,
        speed_scale=cfg.speed_scale,
        randomize_dynamics=cfg.dynamics,
        layout=cfg.layout,
        hold_after_success=cfg.hold_after_success,
        retreat_after_success_m=cfg.retreat_after_success_m,
        protective_stop=cfg.protective_stop,
    )


def default_out(cfg: GenerateConfig, strategy: str) -> Path:
    """runs/<task>/<strategy> for autotrialgen, runs/<task>/<method> for the others."""
    return Path(f"runs/{cfg.task}/{strategy if cfg.method == 'autotrialgen' else cfg.method}")


def generate(cfg: GenerateConfig) -> dict:
    """Run (or resume, or extend) a generation run; returns its stats (also in ``stats.json``)."""
    spec = load_spec(cfg.task)
    if cfg.num < 1:
        raise UsageError(f"--num must be at least 1, got {cfg.num}")
    if cfg.max_attempts is not None and cfg.max_attempts < 1:
        raise UsageError(f"--max-attempts must be at least 1, got {cfg.max_attempts}")
    max_attempts = cfg.max_attempts or 10 * cfg.num + 20
    check_seed_range("--seed", cfg.seed, max_attempts)
    if cfg.ray_address and cfg.workers < 1:  # Ray tasks in flight: the cluster's cores, not ours
        raise UsageError(f"--workers must be at least 1, got {cfg.workers}")
    workers = cfg.workers if cfg.ray_address else cap_workers("--workers", cfg.workers)
    if min(cfg.lambda_manip, cfg.lambda_prox, cfg.alpha, cfg.beta) < 0:
        raise UsageError("--lambda-manip, --lambda-prox, --alpha and --beta must not be negative")
    if cfg.term_offset is not None and not 0 <= cfg.term_offset[0] <= cfg.term_offset[1]:
        raise UsageError(f"--term-offset needs 0 <= low <= high, got {cfg.term_offset[0]} {cfg.term_offset[1]}")
    given = (
        cfg.interpolation_steps,
        cfg.fixed_steps,
        cfg.action_noise,
        cfg.hold_after_success,
        cfg.retreat_after_success_m,
        cfg.protective_stop,
    )
    if min(v or 0 for v in given) < 0:
        raise UsageError(
            "--interpolation-steps, --fixed-steps, --action-noise, --hold-after-success, "
            "--retreat-after-success-m and --protective-stop must not be negative"
        )
    if (cfg.protective_stop or 0) >= 1:
        raise UsageError(f"--protective-stop is a fraction of P_max below 1, got {cfg.protective_stop}")
    library = load_library(cfg.skills or Path(f"runs/{cfg.task}/skills"), spec)
    options = generation_options(cfg)
    check_library(spec, library, options)
    out = output_folder(cfg.out or default_out(cfg, options.strategy), "--out", ("run.json",))
    cfg = replace(cfg, workers=workers, out=out)
    store = RunStore(
        out, dict(task=cfg.task, env_id=spec.env_id, seed=cfg.seed, library=library.digest, **asdict(options))
    )
    if cfg.adopt is not None:
        adopted = store.adopt(*read_adoption(cfg.adopt))
        if adopted and cfg.progress:
            print(f"{out}: {adopted} failed attempts adopted from {cfg.adopt}", flush=True)
    env_kwargs = demo_env_kwargs(cfg.dynamics, options.layout)
    subtasks = [s.name for s in spec.subtasks]
    outcomes = store.done()
    if (
        settle(outcomes, cfg.num, max_attempts) is not None
        and (previous := store.stats())
        and previous["num"] == cfg.num
        and (out / "trajectory.h5").is_file()
    ):
        return previous  # a finished run is not redone
    started = time.perf_counter()
    if settle(outcomes, cfg.num, max_attempts) is None:
        try:
            _run_attempts(
                cfg,
                store,
                outcomes,
                max_attempts,
                _backend(cfg, library, options),
                (spec.env_id, env_kwargs, spec.max_episode_steps, subtasks),
            )
        finally:
            store.add_wall_time(time.perf_counter() - started)
    chosen, counted = settle(outcomes, cfg.num, max_attempts)
    store.assemble(chosen, spec.env_id, env_kwargs, spec.max_episode_steps, subtasks)
    used: dict[str, int] = {}
    for i in chosen:
        for key in outcomes[i]["skills"]:
            used[key] = used.get(key, 0) + 1
    stats = dict(
        task=cfg.task,
        method=cfg.method,
        strategy=options.strategy,
        seed=cfg.seed,
        num=cfg.num,
        **run_stats([outcomes[i] for i in range(counted)]),
        wall_s=round(store.wall_time(), 2),
        workers=cfg.workers,
        backend="ray" if cfg.ray_address else "local",
        skills_used=dict(sorted(used.items())),
        options=json.loads(json.dumps(asdict(options))),
    )  # as stats.json holds them (tuples as lists)
    if options.records_after_success:
        # of the kept demos, those whose task still held at their last step
        stats["held_after_success"] = sum(bool(outcomes[i].get("held")) for i in chosen)
    store.write_stats(stats)
    if cfg.videos:
        from atg_maniskill.generate.video import render_videos

        render_videos(out, min(cfg.videos, len(chosen)))
    return stats


def _run_attempts(
    cfg: GenerateConfig,
    store: RunStore,
    outcomes: dict[int, dict],
    max_attempts: int,
    backend: Backend,
    dataset_info: tuple,
) -> None:
    """Keep the backend busy with the lowest attempts not yet committed until the run is decided."""
    in_flight: set[int] = set()
    successes = sum(o["success"] for o in outcomes.values())
    bar = tqdm(
        total=cfg.num,
        initial=min(successes, cfg.num),
        desc=f"{cfg.task} {cfg.method}",
        unit="demo",
        disable=not cfg.progress,
    )
    try:
        while settle(outcomes, cfg.num, max_attempts) is None:
            for i in range(max_attempts):
                if len(in_flight) >= backend.capacity:
                    break
                if i not in outcomes and i not in in_flight:
                    backend.submit(i, cfg.seed + i)
                    in_flight.add(i)
            outcome, episode = backend.next_result()
            store.commit(outcome, episode, *dataset_info)
            outcomes[outcome.index] = asdict(outcome)
            in_flight.discard(outcome.index)
            successes += outcome.success
            bar.n = min(successes, cfg.num)
            bar.set_postfix(attempts=len(outcomes), rate=f"{successes / len(outcomes):.0%}")
            bar.refresh()
    finally:
        bar.close()
        backend.close()
