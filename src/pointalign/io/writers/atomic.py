"""Writing outputs atomically, all or nothing, never replacing a file without ``overwrite``."""

from __future__ import annotations

import os
import stat
from collections.abc import Iterable, Mapping

from ...errors import InputError, OutputExistsError
from ..files import check_name, special_kind


def check_outputs(
    paths: Iterable[str | None],
    overwrite: bool,
    make_folders: bool = False,
    stdout: bool = False,
    inputs: Iterable[str | None] = (),
) -> None:
    """Fail before any work when an output exists (and may not be replaced) or cannot be created.

    Never replaced, even with ``overwrite``: an input of the same run (its real path, after symlinks, or
    the same inode: a hard link), and
    an existing file that is not a regular file (a symlink, a device, a FIFO, a socket).

    ``make_folders`` creates missing folders (as ``mkdir -p``): a batch manifest names outputs like
    ``out/T1.txt`` for many rows; a single ``align`` does not, as ``cp`` does not. ``stdout``: one
    output may be ``-`` (standard output); otherwise ``-`` is refused, never written as a file named ``-``."""
    seen: set[str] = set()
    inputs = [p for p in inputs if p]
    for name in (*inputs, *(p for p in paths if p)):
        check_name(name)
    read = {os.path.realpath(p) for p in inputs}
    read_inodes = {_inode(p) for p in inputs} - {None}  # a hard link is the same file under another name
    for path in paths:
        if path is None:
            continue
        if path == "-":
            if not stdout:
                raise InputError("-: standard output is not an output here (name a file)")
            if "-" in seen:
                raise InputError("-: only one output can go to standard output")
            seen.add("-")
            continue
        if os.path.basename(path) == "-":
            raise InputError(f"{path}: a file named '-' is refused (a bare '-' means standard output)")
        real = os.path.realpath(path)
        if real in seen:
            raise InputError(f"{path}: named for two outputs")
        seen.add(real)
        if real in read or (_inode(path) in read_inodes):
            raise InputError(f"{path}: is also an input of this run; write the output to another file")
        if os.path.isdir(path):
            raise InputError(f"{path}: is a directory, expected a file name for an output")
        if os.path.lexists(path):
            mode = os.lstat(path).st_mode
            kind = "symbolic link" if stat.S_ISLNK(mode) else special_kind(mode)
            if kind is not None:
                raise InputError(f"{path}: exists and is not a regular file ({kind}); it is never replaced")
        if os.path.exists(path) and not overwrite:
            raise OutputExistsError(f"{path}: already exists (use --overwrite to replace it)")
        folder = os.path.dirname(os.path.abspath(path))
        if not os.path.isdir(folder) and make_folders:
            try:
                os.makedirs(folder, exist_ok=True)
            except OSError as exc:
                raise InputError(f"{path}: cannot create the folder {folder} ({exc.strerror or exc})") from None
        if not os.path.isdir(folder):
            raise InputError(f"{path}: the folder {folder} does not exist")


def _inode(path: str) -> tuple[int, int] | None:
    """(device, inode) of an existing file, after symlinks; None when there is none to compare."""
    try:
        status = os.stat(path)
    except (OSError, ValueError):
        return None
    return (status.st_dev, status.st_ino)


# The files the running command created (nothing was there before): a command stopped after writing them
# (a Ctrl-C or SIGTERM while it prints its summary) removes them again, so that a stopped command leaves
# nothing (cli/boundary.py). A file it replaced with --overwrite stays: what it held is gone either way.
_CREATED: list[str] = []


def remove_created() -> None:
    """Remove the files the stopped command had created."""
    for path in _CREATED:
        try:
            os.unlink(path)
        except OSError:
            pass
    _CREATED.clear()


def keep_created() -> None:
    """The files written so far stand whatever stops the command later (a batch's finished rows)."""
    _CREATED.clear()


def write_outputs(payloads: Mapping[str, bytes], overwrite: bool) -> None:
    """Write every file to a temporary name beside it, then rename them all into place.

    Without ``overwrite`` the final step is a hard link, which fails rather than replace a file
    that appeared meanwhile; if any step fails, the outputs already placed are removed again.
    """
    staged: list[tuple[str, str]] = []
    placed: list[str] = []
    current = ""
    to_stdout = payloads.get("-")
    existed = {path for path in payloads if path != "-" and os.path.lexists(path)}
    try:
        for path, data in payloads.items():
            if path == "-":
                continue
            current = path
            folder = os.path.dirname(os.path.abspath(path))
            import tempfile  # here: a run that writes no file does not import it (nor shutil, random)

            fd, temporary = tempfile.mkstemp(prefix=".pointalign-", dir=folder)
            staged.append((temporary, path))
            with os.fdopen(fd, "wb") as handle:
                if hasattr(data, "write_to"):  # a cloud written chunk by chunk (pipeline.out_of_core.write)
                    data.write_to(handle)
                else:
                    handle.write(data)
            os.chmod(temporary, 0o666 & ~_umask())  # mkstemp makes 0600; outputs get the usual mode
        for temporary, path in staged:
            if overwrite:
                os.replace(temporary, path)
            else:
                _place_new(temporary, path)
            placed.append(path)
    except BaseException as exc:
        for temporary, _ in staged:
            if os.path.exists(temporary):
                os.unlink(temporary)
        if not overwrite:
            for path in placed:
                os.unlink(path)
        if isinstance(exc, OSError):
            # A full disk, a read-only folder, a missing permission: the user's to fix, not a bug.
            raise InputError(f"{current}: cannot write ({exc.strerror or exc})") from None
        raise
    _CREATED.extend(path for path in placed if path not in existed)
    if to_stdout is not None:  # last: every file is in place when the data reach the pipe
        from ..stdio import write_stdout

        if hasattr(to_stdout, "write_to"):  # a pipe cannot seek back to a header: encoded whole, then sent
            import io

            buffer = io.BytesIO()
            to_stdout.write_to(buffer)
            to_stdout = buffer.getvalue()

        write_stdout(to_stdout)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _place_new(temporary: str, path: str) -> None:
    try:
        os.link(temporary, path)
    except FileExistsError:
        raise OutputExistsError(f"{path}: already exists (use --overwrite to replace it)") from None
    except OSError:  # a filesystem without hard links: check, then rename
        if os.path.exists(path):
            raise OutputExistsError(f"{path}: already exists (use --overwrite to replace it)") from None
        os.replace(temporary, path)
        return
    os.unlink(temporary)
