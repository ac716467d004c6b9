"""What the tests locate on this machine: the repository's folders and the C compiler."""
import shutil
import tomllib
from pathlib import Path

#: The repository's root.
ROOT = Path(__file__).resolve().parents[1]
#: The shipped system descriptions (``cosim/systems/*.toml``).
SYSTEMS = ROOT / "cosim" / "systems"


def system_data(name):
    """The TOML table of the shipped description ``name`` (a fresh copy to change)."""
    return tomllib.loads((SYSTEMS / f"{name}.toml").read_text())


def c_compiler(names=("cc", "gcc", "clang")):
    """The path of the first of ``names`` on PATH, or None when none is there."""
    for name in names:
        path = shutil.which(name)
        if path:
            return path
    return None
