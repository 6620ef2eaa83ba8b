"""Output paths checked before any work (``--out``, ``--video``): one-line refusals."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from dmfftc.errors import ConfigError
from dmfftc.validation import one_line

__all__ = ["check_output"]


def check_output(path: Path, flag: str, *, file: bool = False) -> None:
    """Refuse an output path that cannot be written, before any work is done.

    Args:
        path: the folder (or, with ``file``, the file) to write.
        flag: the option that named it (``--out``), for the message.
        file: ``path`` is a file (``--video``) rather than a folder.

    Raises:
        ConfigError: an existing file where a folder goes (or a folder where a file
            goes), a file on the way, a name too long, or a folder not writable.
    """
    shown = one_line(str(path))
    if not str(path).strip():
        raise ConfigError(f"{flag} must be a path, got an empty string")
    if len(shown) > 80:
        shown = shown[:77] + "..."
    target = path.absolute()
    for part in target.parts:
        # the atomic write uses a hidden ".<name>.xxxxxxxx" folder beside the target
        if len(os.fsencode(part)) + (10 if part == target.name else 0) > 255:
            raise ConfigError(
                f"{flag}: the name {one_line(part[:30])}... is {len(part)} characters; "
                f"at most 245 are allowed"
            )
    if file and target.is_dir():
        raise ConfigError(f"{flag} {shown} is a folder; give a file name")
    if not file and target.exists() and not target.is_dir():
        raise ConfigError(f"{flag} {shown} is an existing file; give a folder")
    existing = target if (not file and target.is_dir()) else target.parent
    while not existing.exists():
        existing = existing.parent
    if not existing.is_dir():
        raise ConfigError(f"{flag} {shown}: {one_line(str(existing))} is a file, not a folder")
    try:  # the only sure test (root passes os.access; read-only mounts do not)
        fd, probe = tempfile.mkstemp(prefix=".dmfftc-probe.", dir=existing)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise ConfigError(
            f"{flag} {shown}: the folder {one_line(str(existing))} is not writable "
            f"({exc.strerror}); choose another place"
        ) from None
