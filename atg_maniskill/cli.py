"""The ``atg`` command: one subcommand per pipeline step (see docs/architecture.md)."""

from __future__ import annotations

import argparse
import sys


def _envs(args: argparse.Namespace) -> int:
    """List the registered ATG environments."""
    from mani_skill.utils.registration import REGISTERED_ENVS

    import atg_maniskill  # noqa: F401  (registers the envs)

    for env_id, spec in sorted(REGISTERED_ENVS.items()):
        if env_id.startswith("ATG-"):
            doc = (spec.cls.__doc__ or "").strip().splitlines()
            print(f"{env_id:32s} {doc[0] if doc else ''}")
    return 0


def _check(args: argparse.Namespace) -> int:
    """Check that SAPIEN finds a render device and an env steps."""
    import gymnasium as gym
    import sapien

    import atg_maniskill  # noqa: F401

    summary = sapien.render.get_device_summary()
    if "Supported: 1" not in summary:
        print("error: SAPIEN finds no supported Vulkan device; run `make install`", file=sys.stderr)
        return 1
    env = gym.make("ATG-EmptyTable-v1")
    env.reset(seed=0)
    env.step(env.action_space.sample())
    env.close()
    print("ok: render device found and ATG-EmptyTable-v1 steps")
    return 0


def _not_built(step: str, issue: int):
    def run(args: argparse.Namespace) -> int:
        print(f"error: `atg {step}` is not built yet (tracked in issue #{issue})", file=sys.stderr)
        return 2

    return run


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="atg", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    sub.add_parser("envs", help=_envs.__doc__).set_defaults(func=_envs)
    sub.add_parser("check", help=_check.__doc__).set_defaults(func=_check)
    gen = sub.add_parser("generate", help="generate demonstrations by trial and error (not built yet)")
    gen.add_argument("task")
    gen.set_defaults(func=_not_built("generate", 6))
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
