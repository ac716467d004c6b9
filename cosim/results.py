"""Writing results atomically: CSV (fmpy's quoted-header format), JSON."""
import json
import os
from pathlib import Path
import tempfile

import numpy as np

CSV_FIRST = ("time", "q1", "q2", "p1", "p2", "u", "theta_hat", "Hd", "yd")


def _atomic_write(path, write):
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as f:
            write(f)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def write_csv(path, result):
    """Write a structured array as CSV, standard columns first; readable by fmpy.util.read_csv."""
    names = [n for n in CSV_FIRST if n in result.dtype.names]
    names += [n for n in result.dtype.names if n not in names]
    data = np.column_stack([result[n] for n in names]) if len(result) else np.zeros((0, len(names)))
    header = ",".join(f'"{n}"' for n in names)
    return _atomic_write(path, lambda f: np.savetxt(f, data, delimiter=",", fmt="%.16g",
                                                    header=header, comments=""))


def write_json(path, obj):
    return _atomic_write(path, lambda f: json.dump(obj, f, indent=2, sort_keys=False))
