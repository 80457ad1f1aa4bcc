"""Load a script from tools/ as a module, for the tests of its functions (tools/ is not a package)."""
import importlib.util

from ttlib import config


def load_tool(name: str):
    spec = importlib.util.spec_from_file_location(name, config.REPO_ROOT / "tools" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module
