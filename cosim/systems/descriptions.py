"""The system descriptions shipped in ``cosim/systems/`` and users' files: find and load them."""
from pathlib import Path

from controller.errors import DescriptionError

SYSTEM_DIR = Path(__file__).resolve().parent

# controller.system is imported where a description is read, not here: it imports sympy
# (the extra [design]), which a loop with a committed runtime (the IWIP's) never needs.


def available():
    """Names of the shipped system descriptions."""
    return sorted(p.stem for p in SYSTEM_DIR.glob("*.toml"))


def path_of(name_or_path):
    """The description file of a shipped system's name or of a user's path (resolved)."""
    path = Path(name_or_path)
    if path.suffix == ".toml" and path.is_file():
        return path.resolve()
    shipped = SYSTEM_DIR / f"{name_or_path}.toml"
    if shipped.is_file():
        return shipped
    if path.suffix == ".toml":
        raise DescriptionError(f"system description not found: {name_or_path}")
    raise DescriptionError(f"unknown system {name_or_path!r} (shipped: "
                           f"{', '.join(available())}; or give a path to a .toml file)")


def load(name_or_path):
    """A shipped description by name (``"iwip"``) or a user's TOML file by path. A user's
    file may not take a shipped system's name (the FMUs and modules are named after it).
    A description with ``[design.target]`` comes with its free gains solved for the target
    poles (:func:`controller.tuning.tuned`; an unreachable target is refused)."""
    from controller import system

    path = path_of(name_or_path)
    s = system.load(path)
    shipped = SYSTEM_DIR / f"{s.name}.toml"
    if path.parent != SYSTEM_DIR and shipped.is_file():
        raise DescriptionError(f"{path}: name {s.name!r} is a shipped system's "
                               "(cosim/systems/); give yours another name")
    if s.target is None:
        return s
    from controller import tuning       # scipy and the designer: only for a target

    return tuning.tuned(s)
