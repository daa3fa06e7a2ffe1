"""``atg ledger verify``: rerun a sample of recorded jobs from nothing and hold what they measure
against their records. Generation and evaluation are deterministic on one machine, so any difference
is a reproducibility failure; each is reported with how this machine's environment differs from the
record's (``ledger.environment``), since another CPU or package version changes a simulation's last
digits, which contacts can grow. A rerun in another environment whose outcomes all agree with the
record's, and whose numbers agree within ``ledger.ALIKE_REL``, passes and is reported as alike. Only
records whose recorded cost, inputs included, fits the time budget are sampled, so the check runs on
a fresh clone in minutes; ``made_here`` samples only jobs measured in this environment, and holds each
rerun against that measurement."""

from __future__ import annotations

import random
import tempfile
from pathlib import Path

from atg_maniskill.harness.config import HarnessConfig, LedgerVerifyConfig
from atg_maniskill.harness.launch import run_jobs
from atg_maniskill.harness.ledger import (
    LedgerError,
    alike,
    differences,
    environment,
    environment_differences,
    find_record,
    job_of,
    read_ledger,
    record_made_in,
)


def _inputs(name: str, records: dict[str, dict]) -> set[str]:
    """The record's own name and those of everything it was made from."""
    out = {name}
    for need in records[name]["needs"]:
        out |= _inputs(need, records)
    return out


def recorded_cost_s(name: str, records: dict[str, dict]) -> float | None:
    """Seconds the record and its inputs took when they were made; None when one lacks its wall time."""
    try:
        times = [records[n]["made"].get("wall_s") for n in _inputs(name, records)]
    except KeyError:
        return None
    return None if None in times else float(sum(times))


def verify(cfg: LedgerVerifyConfig) -> dict:
    """Rerun ``cfg.sample`` records (drawn with ``cfg.seed`` among those that fit ``cfg.budget_min``,
    and with ``cfg.made_here`` among those measured here) and their inputs in an empty cache; returns the
    picks, per rerun record its differences from the record (with ``made_here``, from what this
    environment measured, where it did: ``against_rebuilt`` names those held against a filed rebuild),
    where it differs, how the environments do (empty for the same one), and the records that differ
    alike, in another environment (``ledger.alike``: the same outcomes, numbers within ``ALIKE_REL``), with
    their largest relative difference: those are not failures. Any difference in the same environment is one."""
    records = read_ledger(cfg.ledger)
    if not records:
        raise LedgerError(f"{cfg.ledger}: no records to verify")
    here = environment()
    expected = dict(records)
    if cfg.made_here:
        measured_here = {n: record_made_in(cfg.ledger, r, here) for n, r in records.items()}
        expected.update({n: r for n, r in measured_here.items() if r is not None})
    costs = {name: recorded_cost_s(name, records) for name in records}
    fits = sorted(
        n
        for n, c in costs.items()
        if c is not None and c <= 60 * cfg.budget_min and (not cfg.made_here or measured_here[n] is not None)
    )
    picks = random.Random(cfg.seed).sample(fits, min(cfg.sample, len(fits)))
    checked: dict[str, list[str]] = {}
    elsewhere: dict[str, list[str]] = {}
    alike_elsewhere: dict[str, float] = {}
    with tempfile.TemporaryDirectory(prefix="atg-verify-") as tmp:
        fresh = HarnessConfig(cache=Path(tmp) / "cache", ledger=Path(tmp) / "ledger", workers=cfg.workers)
        for name in picks:
            job = job_of(name, records)
            run_jobs([job], fresh, f"verify {name}")
            for rerun in sorted(_inputs(name, records)):
                new = find_record(fresh.ledger, job_of(rerun, records))
                checked[rerun] = differences(expected[rerun], new) if new else ["not rerun"]
                if new and checked[rerun]:
                    elsewhere[rerun] = environment_differences(expected[rerun]["made"], new["made"])
                    if elsewhere[rerun] and (rel := alike(expected[rerun], new)) is not None:
                        alike_elsewhere[rerun] = rel
    return dict(
        records=len(records),
        within_budget=len(fits),
        picks=picks,
        cost_s={n: costs[n] for n in picks},
        checked=checked,
        elsewhere=elsewhere,
        alike=alike_elsewhere,
        failed=sorted(n for n, d in checked.items() if d and n not in alike_elsewhere),
        against_rebuilt=sorted(n for n in checked if expected[n] is not records[n]),
    )
