"""Atomic output files: written beside their targets, renamed into place only
when every one of them is complete, so a failure leaves no partial output."""

import contextlib
import os
from pathlib import Path
import tempfile

from ..errors import ClrenderError


def _umask():
    mask = os.umask(0)
    os.umask(mask)
    return mask


def check_writable(path, key="-o"):
    """Before any work: `path` is not a directory and its directory exists and
    takes a new file (a probe file is created and removed)."""
    path = Path(path)
    if path.is_dir():
        raise ClrenderError("is a directory, expected a file name", path, key)
    directory = path.parent
    if not directory.is_dir():
        raise ClrenderError(f"output directory {directory} does not exist", path, key)
    try:
        fd, probe = tempfile.mkstemp(prefix=f".{path.name}.", dir=directory)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise ClrenderError(f"cannot write to {directory} ({exc.strerror})", path, key) from None


@contextlib.contextmanager
def atomic_paths(*paths, key="-o"):
    """Yields one temporary path per target; on success all are renamed into
    place with the permissions of a normal file (0666 less the umask), on any
    failure all are removed."""
    targets = [Path(p) for p in paths]
    temporaries = []
    try:
        for target in targets:
            fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=target.suffix,
                                       dir=target.parent)
            os.close(fd)
            temporaries.append(tmp)
        yield temporaries
        mode = 0o666 & ~_umask()
        for tmp, target in zip(temporaries, targets):
            os.chmod(tmp, mode)
            os.replace(tmp, target)
    except OSError as exc:
        raise ClrenderError(f"cannot write ({exc.strerror})", targets[0], key) from None
    finally:
        for tmp in temporaries:
            if os.path.exists(tmp):
                os.unlink(tmp)


def write_text(path, text):
    with atomic_paths(path) as (tmp,):
        with open(tmp, "w", newline="") as handle:
            handle.write(text)
