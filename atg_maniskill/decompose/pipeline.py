"""`atg decompose`: source demos -> discriminators -> segmentation -> skill library."""

from __future__ import annotations

import logging
import os
from dataclasses import dataclass
from pathlib import Path

from atg_maniskill.decompose.library import ValidationError, build_library, build_source_demos, segment, write_skills
from atg_maniskill.decompose.sandbox import Sandbox, SandboxError
from atg_maniskill.decompose.synth import load_demo_states, synthesize
from atg_maniskill.decompose.vlm import VLMError, ask_vlm, build_prompt, pose_arrays
from atg_maniskill.demos.dataset_reader import read_dataset
from atg_maniskill.envs.spec import TaskSpec

log = logging.getLogger(__name__)


@dataclass
class VLMConfig:
    url: str
    model: str
    timeout_s: float = 120.0
    fallback: bool = True
    """Fall back to ``synth`` (saying why) when the VLM's code fails; off: fail instead."""


class DecompositionError(RuntimeError):
    """The discriminators could not be made to segment the source demos."""


def discriminator_names(spec: TaskSpec) -> list[str]:
    return [f"subtask_{k}_{s.name}" for k, s in enumerate(spec.subtasks)]


def segment_demos(code: str, spec: TaskSpec, demos: list[list[dict]]):
    """Run the code in the sandbox on every demo; the segmentations, or the sandbox/validation error."""
    with Sandbox(code, discriminator_names(spec)) as sandbox:
        return [segment(sandbox.evaluate(states), states, spec, i) for i, states in enumerate(demos)]


def decompose(spec: TaskSpec, source: Path, out: Path, backend: str = "synth", vlm: VLMConfig | None = None) -> dict:
    """Write ``out``/{prompt.txt, discriminators.py, segmentation.json, library.json, library.npz,
    source_demos.npz}."""
    _, arrays = read_dataset(source)
    demos = load_demo_states(source)
    prompt = build_prompt(spec, len(demos))
    used, note = backend, None
    segmentations = None
    if backend == "vlm":
        if vlm is None:
            raise ValueError("the vlm backend needs --vlm-url and --vlm-model")
        try:
            code = ask_vlm(
                prompt,
                source / "scene.png",
                pose_arrays(demos, spec),
                vlm.url,
                vlm.model,
                os.environ.get("ATG_VLM_API_KEY"),
                vlm.timeout_s,
            )
            segmentations = segment_demos(code, spec, demos)
        except (VLMError, SandboxError, ValidationError) as e:
            if not vlm.fallback:
                raise DecompositionError(f"vlm: {e}") from None
            note = f"vlm failed ({e}); fell back to synth"
            log.warning(note)
            used = "synth"
    elif backend != "synth":
        raise ValueError(f"unknown backend {backend!r}; use synth or vlm")
    if used == "synth":
        code = synthesize(spec, demos)
        try:
            segmentations = segment_demos(code, spec, demos)
        except (SandboxError, ValidationError) as e:
            raise DecompositionError(f"synth: {e}") from None
    entries, lib_arrays = build_library(spec, arrays, segmentations)
    segmentation = [
        dict(
            demo=i,
            subtask_ends=s.ends,
            object_centric_starts=s.starts,
            free_space=[[(s.ends[k - 1] + 1) if k else 0, s.starts[k] - 1] for k in range(len(s.ends))],
        )
        for i, s in enumerate(segmentations)
    ]
    write_skills(
        out,
        prompt=prompt,
        code=code,
        segmentation=segmentation,
        entries=entries,
        arrays=lib_arrays,
        source_arrays=build_source_demos(spec, arrays, segmentations),
        backend=used,
    )
    return dict(backend=used, note=note, demos=len(demos), skills=len(entries), segmentation=segmentation)
