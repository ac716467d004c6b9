"""The user's cache folder and the designs kept there, keyed by content.

A design is a pure function of its description's content, the designer's source and the
sympy and Python versions; :func:`memoized` keeps each derived object (a pickle) under the
digest of all four, in ``cache_dir()/designs``, so that ``idapbc design``, ``build``,
``generate``, ``run`` of a described system and the tests derive a system once. Each entry
carries the SHA-256 of its payload: a corrupt, truncated or unreadable entry is detected,
derived again and rewritten, never used. ``IDAPBC_DESIGN_CACHE=off`` (or mutation testing's
``MUTANT_UNDER_TEST``, whose mutants share one source file) derives every time.

No sympy here: the key is computed from the description's fields by :func:`fingerprint`.
"""
import dataclasses
import hashlib
import os
import pickle
import platform
import sys
import tempfile
from importlib import metadata
from pathlib import Path

_CONTROLLER = Path(__file__).resolve().parent
#: The designer's own source: what a design depends on (the code generator does not).
_DESIGNER = [_CONTROLLER / f"{name}.py" for name in (
    "cache", "calculus", "constant", "description", "errors", "estimation", "family",
    "numerical", "reader", "sections", "series", "symbolic", "symbolic_design", "system",
    "values", "varying")] + [
    _CONTROLLER.parent / "plant_model" / "hamiltonian.py"]
_MAGIC = b"idapbc-design-1\n"


def cache_dir():
    """The user's cache folder: ``$IDAPBC_CACHE``, else ``$XDG_CACHE_HOME/idapbc``, else
    ``~/.cache/idapbc``."""
    root = os.environ.get("IDAPBC_CACHE")
    if root:
        return Path(root)
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg) if xdg else Path.home() / ".cache") / "idapbc"


def enabled():
    """False when designs must be derived every time (``IDAPBC_DESIGN_CACHE=off``, or a
    mutation-testing run)."""
    return (os.environ.get("IDAPBC_DESIGN_CACHE", "on").lower() not in ("0", "off", "no")
            and "MUTANT_UNDER_TEST" not in os.environ)


def _canonical(value):
    """A deterministic text of ``value``: sympy objects by ``srepr`` (names and
    assumptions), containers and dataclasses field by field."""
    if type(value).__module__.startswith("sympy."):
        return sys.modules["sympy"].srepr(value)
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return (type(value).__name__ + "("
                + ", ".join(f"{f.name}={_canonical(getattr(value, f.name))}"
                            for f in dataclasses.fields(value)) + ")")
    if isinstance(value, dict):
        return "{" + ", ".join(f"{_canonical(k)}: {_canonical(v)}"
                               for k, v in value.items()) + "}"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_canonical(v) for v in value) + "]"
    return repr(value)


def fingerprint(system):
    """The digest of a description's content (every field but its file's path, which only
    names it in messages)."""
    fields = {f.name: getattr(system, f.name) for f in dataclasses.fields(system)
              if f.name != "path"}
    return hashlib.sha256(_canonical(fields).encode()).hexdigest()


def _versions():
    try:
        sympy = metadata.version("sympy")
    except metadata.PackageNotFoundError:
        sympy = "none"
    return f"sympy {sympy}; python {platform.python_implementation()} {sys.version}"


_SOURCE_DIGEST = []


def _designer_digest():
    if not _SOURCE_DIGEST:
        h = hashlib.sha256(_versions().encode())
        for path in _DESIGNER:
            h.update(path.name.encode() + b"\0" + path.read_bytes())
        _SOURCE_DIGEST.append(h.hexdigest())
    return _SOURCE_DIGEST[0]


def entry(kind, system):
    """The cache file of the object ``kind`` (``"design"``, ``"estimation"``) of
    ``system``."""
    key = hashlib.sha256(f"{kind}\0{fingerprint(system)}\0{_designer_digest()}".encode())
    return cache_dir() / "designs" / f"{system.name}-{kind}-{key.hexdigest()[:32]}.pickle"


def read(path):
    """The object kept at ``path``, or None when there is none or it is corrupt."""
    try:
        blob = Path(path).read_bytes()
    except OSError:
        return None
    head, digest, payload = blob[:len(_MAGIC)], blob[len(_MAGIC):len(_MAGIC) + 64], \
        blob[len(_MAGIC) + 64:]
    if head != _MAGIC or digest != hashlib.sha256(payload).hexdigest().encode():
        return None
    try:
        return pickle.loads(payload)
    except Exception:                   # a payload pickled by another sympy: derive again
        return None


def write(path, obj):
    """Keep ``obj`` at ``path`` (atomically; a folder that cannot be written is skipped:
    the cache only saves time)."""
    payload = pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL)
    blob = _MAGIC + hashlib.sha256(payload).hexdigest().encode() + payload
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")
        with os.fdopen(fd, "wb") as f:
            f.write(blob)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except OSError:
        return False
    return True


def memoized(kind, system, derive, attach):
    """``derive()`` kept in the cache under ``(kind, system)``: read when a sound entry
    exists, else derived and written. ``attach(obj)`` gives a read object the caller's
    ``system`` back (its path names the caller's file in messages)."""
    if not enabled():
        return derive()
    path = entry(kind, system)
    obj = read(path)
    if obj is not None:
        return attach(obj)
    obj = derive()
    write(path, obj)
    return obj
