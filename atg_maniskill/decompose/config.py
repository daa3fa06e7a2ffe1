"""The typed settings of ``atg decompose``, with no heavy imports (its ``--help`` loads nothing else)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Literal

import tyro


@dataclass
class DecomposeConfig:
    """Decompose the source demos into subtask discriminators and an object-centric skill library."""

    task: Annotated[str, tyro.conf.Positional, tyro.conf.arg(metavar="TASK")]
    """Task name (a file stem in tasks/)."""
    backend: Literal["synth", "vlm"] = "synth"
    """synth: write discriminators from the demos offline; vlm: ask a VLM endpoint."""
    source: Path | None = None
    """Source demos folder (default runs/<task>/source)."""
    out: Path | None = None
    """Output folder (default runs/<task>/skills)."""
    vlm_url: str | None = None
    """OpenAI-compatible base URL (…/v1); the key is read from ATG_VLM_API_KEY."""
    vlm_model: str | None = None
    """Model name sent to the endpoint."""
    vlm_timeout: float = 120.0
    """Seconds the whole exchange with the endpoint may take (one deadline)."""
    fallback: bool = True
    """Fall back to synth (saying why) when the VLM's code fails; --no-fallback: fail instead."""
