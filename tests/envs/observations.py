"""Helpers shared by the env tests."""


def leaves(obs):
    """Every tensor (or array) of a nested observation dict, in order."""
    if isinstance(obs, dict):
        for v in obs.values():
            yield from leaves(v)
    else:
        yield obs
