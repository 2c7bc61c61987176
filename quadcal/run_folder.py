"""Run folders claimed for one run at a time, and never over another run's log unless asked.

`claim_run_folder` creates the folder and takes an exclusive `flock` on the folder itself (no lock file to
go stale: the kernel drops the lock with the last process holding it, which includes the recorder's writer
process, so a folder stays claimed until its log is finished). A second run fails to take it at once.
A folder that holds a run's log (run.mcap or summary.json) is refused unless `overwrite`, which first deletes
the outputs a run writes there — RUN_OUTPUTS and the plots (*.png) at the folder's top level — and nothing
else: files of other origins (notes, a sweep's point.json and stderr.txt) and subfolders stay.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
from collections.abc import Iterable, Iterator
from pathlib import Path

from quadcal.errors import InputError

RUN_LOG_FILES = ("run.mcap", "summary.json")  # either one means the folder holds a run
RUN_OUTPUTS = RUN_LOG_FILES + ("report.md", "calibrated_profile.yaml")
PLOT_SUFFIX = ".png"


def run_outputs(folder: Path) -> list[Path]:
    """The files a run writes that are in `folder` now. A symlink by such a name counts too (a run would write
    through it); deleting it deletes the link, not what it points to."""
    return sorted(p for p in folder.iterdir() if (p.is_file() or p.is_symlink())
                  and (p.name in RUN_OUTPUTS or p.suffix == PLOT_SUFFIX))


@contextlib.contextmanager
def claim_run_folder(folder: Path, *, overwrite: bool = False, protected: Iterable[Path] = (),
                     option: str = "--out") -> Iterator[Path]:
    """Hold `folder` for one run for the duration of the block; InputError (naming `option`) if another run
    holds it, or if it holds a run's log and not `overwrite`. `protected` files (the run's input profile and
    its parents) are never deleted: an overwrite that would delete one is refused."""
    folder = Path(folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd = os.open(folder, os.O_RDONLY | os.O_DIRECTORY)
    except OSError as exc:
        raise InputError(f"{option} {folder}: cannot create the run folder ({exc.strerror})") from None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise InputError(f"{option} {folder}: another run is using this folder") from None
        _clear(folder, overwrite, {p.resolve() for p in protected}, option)
        yield folder
    finally:
        os.close(fd)  # the lock goes with the last process holding this descriptor


def _clear(folder: Path, overwrite: bool, protected: set[Path], option: str) -> None:
    outputs = run_outputs(folder)
    log = next((p for p in outputs if p.name in RUN_LOG_FILES), None)
    if log is None:
        return
    if not overwrite:
        raise InputError(f"{option} {folder}: holds another run ({log.name}); "
                         "give --overwrite to replace it, or another folder")
    kept = next((p for p in outputs if p.resolve() in protected), None)
    if kept is not None:
        raise InputError(f"{option} {folder} --overwrite: would delete {kept.name}, which this run's profile "
                         "is or inherits; copy it elsewhere first")
    for path in outputs:
        path.unlink(missing_ok=True)
