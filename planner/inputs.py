"""The one way text inputs (rig, style and fault-plan files) are read and checked, and the one way text
that came from a file is made safe to print.

Every problem raises the caller's own error type (RigError, StyleError, ...) with one line naming the
file. The bounds protect the machine, not taste: a real rig or style file is a few kilobytes, nested two
levels deep, with short names.
"""

from __future__ import annotations

import stat
import sys
import zipfile
from collections.abc import Callable
from os import PathLike
from pathlib import Path
from typing import Any

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

MAX_TEXT_FILE_BYTES = 1 << 20  # 1 MiB: the largest rig, style or fault-plan file read
MAX_NESTING = 8  # tables and arrays inside each other (a rig file uses 3)
MAX_STRING_CHARS = 1000  # any one string value or key
MAX_ITEMS = 10_000  # values in all arrays and tables together

MAX_SAMPLES = 2_160_000  # samples of one timed output (6 hours at 100 Hz): ~140 MB per 8-joint array

ErrorType = Callable[[str], Exception]


def check_sample_count(duration_s: float, rate_hz: float, what: str, error: ErrorType) -> None:
    """Refuse (one line) an output of more than MAX_SAMPLES samples: `duration_s` at `rate_hz`."""
    samples = duration_s * rate_hz
    if samples > MAX_SAMPLES:
        longest_min = MAX_SAMPLES / rate_hz / 60
        raise error(f"{what}: {duration_s / 3600:.1f} hours at {rate_hz:g} Hz is {samples:,.0f} samples, more than "
                    f"{MAX_SAMPLES:,}: lower the rate, or keep to {longest_min:.0f} minutes at this rate")


def regular_file_problem(path: str | PathLike[str]) -> str | None:
    """Why `path` cannot be read as an input file (missing, a directory, a FIFO, a device...), or None.
    Never opens it: opening a FIFO would block until someone writes to it."""
    try:
        mode = Path(path).stat().st_mode
    except FileNotFoundError:
        return "no such file"
    except OSError as exc:
        return f"cannot read ({exc.strerror or exc})"
    if stat.S_ISDIR(mode):
        return "is a directory, not a file"
    if not stat.S_ISREG(mode):
        kind = "a named pipe (FIFO)" if stat.S_ISFIFO(mode) else "a device or socket"
        return f"is {kind}, not a regular file"
    return None


def read_bounded(path: str | PathLike[str], error: ErrorType, max_bytes: int, what: str) -> bytes:
    """The bytes of a regular file of at most `max_bytes` (`what` it should be, for the message: "a
    settings file"); a FIFO, a device, a folder or a larger file raises `error` naming it — never read
    into memory first (`/dev/zero` is refused by its kind, a sparse 10 GB file by its size)."""
    problem = input_file_problem(path, max_bytes, what)
    if problem is None:
        try:
            with open(path, "rb") as handle:
                data = handle.read(max_bytes + 1)
        except OSError as exc:
            problem = f"cannot read ({exc.strerror or exc})"
        else:
            if len(data) <= max_bytes:
                return data
            problem = _too_large(max_bytes, what)
    raise error(f"{path}: {problem}")


def input_file_problem(path: str | PathLike[str], max_bytes: int, what: str) -> str | None:
    """Why `path` cannot be read as an input of at most `max_bytes` (not a regular file, or larger), or
    None. Never opens it."""
    problem = regular_file_problem(path)
    if problem is None and Path(path).stat().st_size > max_bytes:
        problem = _too_large(max_bytes, what)
    return problem


def archive_problem(path: str | PathLike[str], max_bytes: int, what: str) -> str | None:
    """Why `path` cannot be read as a zip archive (an .npz) of at most `max_bytes` unpacked — a regular
    file, readable as a zip, its members' sizes within the bound — or None. Reads only its directory."""
    problem = input_file_problem(path, max_bytes, what)
    if problem is not None:
        return problem
    try:
        with zipfile.ZipFile(path) as archive:
            unpacked = sum(member.file_size for member in archive.infolist())
    except (OSError, zipfile.BadZipFile, ValueError) as exc:
        return f"is not {what} ({exc})"
    return _too_large(max_bytes, what) + " (unpacked)" if unpacked > max_bytes else None


def _too_large(max_bytes: int, what: str) -> str:
    size = f"{max_bytes >> 20} MiB" if max_bytes >= 1 << 20 else f"{max_bytes >> 10} KiB"
    return f"is larger than {size}; this is not {what}"


def read_text_file(path: str | PathLike[str], error: ErrorType, max_bytes: int = MAX_TEXT_FILE_BYTES) -> str:
    """The UTF-8 text of a regular file of at most `max_bytes`; anything else raises `error` naming it."""
    data = read_bounded(path, error, max_bytes, "a settings file")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise error(f"{path}: is not UTF-8 text (byte {exc.start})") from None


def parse_toml(text: str, source: str, error: ErrorType) -> dict[str, Any]:
    """TOML text → a dict, within the bounds above; `source` names the file in the one-line error."""
    if len(text) > MAX_TEXT_FILE_BYTES:
        raise error(f"{source}: is larger than {MAX_TEXT_FILE_BYTES // 1024} KiB; this is not a settings file")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{source}: not valid TOML ({exc})") from None
    except RecursionError:
        raise error(f"{source}: nested more than {MAX_NESTING} levels deep") from None
    problem = _size_problem(data)
    if problem:
        raise error(f"{source}: {problem}")
    return data


def _size_problem(data: Any) -> str | None:
    """The first bound the parsed document breaks, or None (walked without recursion)."""
    stack: list[tuple[Any, int]] = [(data, 0)]
    items = 0
    while stack:
        value, depth = stack.pop()
        if depth > MAX_NESTING:
            return f"nested more than {MAX_NESTING} levels deep"
        if isinstance(value, str) and len(value) > MAX_STRING_CHARS:
            return f"a string of {len(value)} characters (at most {MAX_STRING_CHARS})"
        children = list(value.items()) if isinstance(value, dict) else value if isinstance(value, list) else ()
        items += len(children)
        if items > MAX_ITEMS:
            return f"more than {MAX_ITEMS} values; this is not a settings file"
        for child in children:
            if isinstance(child, tuple):  # (key, value) of a table
                key, child = child
                if len(key) > MAX_STRING_CHARS:
                    return f"a key of {len(key)} characters (at most {MAX_STRING_CHARS})"
            stack.append((child, depth + 1))
    return None


def printable(text: str) -> str:
    """`text` with control characters (terminal escape sequences, carriage returns, ...) escaped as
    Python would write them, so that a name from a file cannot drive the terminal."""
    if text.isprintable():
        return text
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)


FORMULA_LEADERS = ("=", "+", "-", "@", "\t", "\r")


def csv_cell(text: str) -> str:
    """A text for a CSV cell that a spreadsheet will not run as a formula (OWASP: prefix a quote)."""
    text = printable(text)
    return "'" + text if text.startswith(FORMULA_LEADERS) else text
