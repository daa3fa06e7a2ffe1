"""Plot one source demo's signals with the boundaries `atg decompose` found (docs/decomposition.png).

Run: ``python scripts/docs/plot_decomposition.py TASK SOURCE_DIR SKILLS_DIR OUT.png [DEMO]``.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from atg_maniskill.decompose.pipeline import discriminator_names
from atg_maniskill.decompose.sandbox import Sandbox
from atg_maniskill.decompose.synth import load_demo_states
from atg_maniskill.envs.spec import load_spec


def main(task: str, source: Path, skills: Path, out: Path, demo: int = 0) -> None:
    spec = load_spec(task)
    states = load_demo_states(source)[demo]
    seg = json.loads((skills / "segmentation.json").read_text())["demos"][demo]
    truth = json.loads((source / "trajectory.json").read_text())["episodes"][demo]["subtask_ends"]
    with Sandbox((skills / "discriminators.py").read_text(), discriminator_names(spec)) as sandbox:
        flags = sandbox.evaluate(states)
    t = np.arange(len(states)) / 20.0
    fig, axes = plt.subplots(3, 1, figsize=(9, 7), sharex=True)
    axes[0].plot(t, [s["gripper"] for s in states], label="gripper command")
    axes[0].plot(t, [20 * s["gripper_opening"] for s in states], label="pad gap x20 (m)")
    for name in spec.objects:
        axes[1].plot(t, [s[f"{name}_pose"][2] for s in states], label=f"{name} z (m)")
        axes[1].plot(
            t,
            [np.linalg.norm(s["tcp_pose"][:3] - s[f"{name}_pose"][:3]) for s in states],
            "--",
            label=f"tcp-{name} distance (m)",
        )
    for k, name in enumerate(discriminator_names(spec)):
        axes[2].step(t, flags[:, k] + 1.2 * k, where="post", label=name)
    for ax in axes:
        for k, (end, start) in enumerate(zip(seg["subtask_ends"], seg["object_centric_starts"])):
            ax.axvline(end / 20.0, color="k", lw=1)
            ax.axvspan(start / 20.0, end / 20.0, color=f"C{k}", alpha=0.08)
        for end in truth:
            ax.axvline(end / 20.0, color="r", lw=1, ls=":")
        ax.legend(loc="upper left", fontsize=7)
    axes[2].set_xlabel("time (s); shaded: object-centric parts; black: found ends; red dotted: recorded ends")
    axes[0].set_title(f"{task}, source demo {demo}: signals and the boundaries the discriminators found")
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    print(f"wrote {out}")


if __name__ == "__main__":
    main(
        sys.argv[1],
        Path(sys.argv[2]),
        Path(sys.argv[3]),
        Path(sys.argv[4]),
        int(sys.argv[5]) if len(sys.argv) > 5 else 0,
    )
