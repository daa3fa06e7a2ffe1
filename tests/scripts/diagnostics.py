"""Loading the diagnostic scripts, which are files beside each other, not modules of the package."""

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

DIAGNOSTICS = Path(__file__).resolve().parents[2] / "scripts" / "diagnostics"


def load_diagnostic(name: str) -> ModuleType:
    """``scripts/diagnostics/<name>.py`` as a module, with its folder on the path while it loads,
    as when it is run (first_place imports first_grasp beside it)."""
    sys.path.insert(0, str(DIAGNOSTICS))
    try:
        spec = importlib.util.spec_from_file_location(name, DIAGNOSTICS / f"{name}.py")
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
    finally:
        sys.path.remove(str(DIAGNOSTICS))
    return module
