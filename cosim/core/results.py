"""Writing results atomically: CSV (fmpy's quoted-header format), JSON."""
import json
import os
import secrets
from pathlib import Path

import numpy as np


def _create_temp(path):
    """A new hidden file next to ``path``, opened for writing: ``(fd, name)``.

    Created with mode 0o666 so that the kernel applies the umask (and any default ACL) as for
    any new file; tempfile.mkstemp would force 0o600. O_EXCL makes the name ours alone.
    """
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_CLOEXEC", 0)
    for _ in range(100):
        tmp = path.parent / f".{path.name}.{secrets.token_hex(4)}.tmp"
        try:
            return os.open(tmp, flags, 0o666), tmp
        except FileExistsError:
            continue
    raise FileExistsError(f"no free temporary name next to {path}")


def _atomic_write(path, write):
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = _create_temp(path)
    try:
        with os.fdopen(fd, "w") as f:
            write(f)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def sample(result, every):
    """Every ``every``-th row of a structured array, and always the last one."""
    if every <= 1 or len(result) <= 1:
        return result
    rows = np.arange(0, len(result), every)
    if rows[-1] != len(result) - 1:
        rows = np.append(rows, len(result) - 1)
    return result[rows]


#: Rows formatted per string operation by :func:`write_csv`.
CSV_CHUNK = 4096


def write_csv(path, result, first=("time",)):
    """Write a structured array as CSV, the columns ``first`` first; readable by
    fmpy.util.read_csv. 17 significant digits, so every double reads back exactly.

    The bytes are those of ``numpy.savetxt(f, data, delimiter=",", fmt="%.17g",
    header=header, comments="")``, which formats each row with Python's ``%`` operator:
    the same operator here, over :data:`CSV_CHUNK` rows at a time.
    """
    names = [n for n in first if n in result.dtype.names]
    names += [n for n in result.dtype.names if n not in names]
    data = np.column_stack([result[n] for n in names]) if len(result) else np.zeros((0, len(names)))
    header = ",".join(f'"{n}"' for n in names)
    row = ",".join(["%.17g"] * len(names)) + "\n"

    def write(f):
        if header:
            f.write(header + "\n")
        for start in range(0, len(data), CSV_CHUNK):
            block = data[start:start + CSV_CHUNK]
            f.write((row * len(block)) % tuple(block.ravel().tolist()))

    return _atomic_write(path, write)


def write_json(path, obj):
    return _atomic_write(path, lambda f: json.dump(obj, f, indent=2, sort_keys=False))
