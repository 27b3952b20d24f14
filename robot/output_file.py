"""Writing an output file all or nothing: a half-written file never stays (an error, a full disk, Ctrl-C)."""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path

from midi_dancer.errors import MidiDancerError


@contextlib.contextmanager
def replacing(path: str | os.PathLike[str], error: Callable[[str], Exception] = MidiDancerError) -> Iterator[Path]:
    """A temporary path beside `path` (same suffix, so writers that go by the suffix work) to write to.
    When the block ends normally it replaces `path` in one step (os.replace) with the permissions a new
    file would get (or the old file's); when the block raises — an error, KeyboardInterrupt — it is
    removed and `path` is left as it was. An OSError becomes `error` with one line naming `path`."""
    out = Path(path)
    target = Path(os.path.realpath(out))  # a symlink's target is replaced (the link kept): never across devices
    temporary: str | None = None
    try:
        handle, temporary = tempfile.mkstemp(prefix=f".{target.name}.", suffix=out.suffix, dir=target.parent)
        os.close(handle)
        yield Path(temporary)
        if target.exists():
            shutil.copymode(target, temporary)
        else:
            os.chmod(temporary, 0o666 & ~_umask())
        os.replace(temporary, target)
    except OSError as exc:
        raise error(f"{out}: cannot write ({exc.strerror or exc}); nothing was written") from None
    finally:
        if temporary is not None and os.path.exists(temporary):
            os.unlink(temporary)


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def check_video(path: str | os.PathLike[str] | None) -> None:
    """Before the work: an MP4 is written through ffmpeg, so without it one line says so (a GIF needs none)."""
    if path is not None and Path(path).suffix.lower() == ".mp4" and shutil.which("ffmpeg") is None:
        raise MidiDancerError(f"{path}: MP4 previews need ffmpeg (apt install ffmpeg; macOS: brew install "
                              "ffmpeg), or write a .gif")
