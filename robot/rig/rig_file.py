"""Editing a rig file as a TOML document: the right table, comments, layout and line endings kept, the
result validated by the rig loader, written atomically with the previous file kept as `.bak`.

`calibrate` (zero, direction, limits of one joint) and `calibrate --latency` write through here. The
joint's `[[joints]]` table is found by its `name` value — whatever its comments, indentation or string
quoting — never by the text of its header line. A default rig (shipped with the package, or the
project's calibration/ folder) is never written: the user is told to copy it first.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import tomlkit
from tomlkit.exceptions import TOMLKitError
from tomlkit.items import Table

from ..output_file import replacing
from .rigs import CALIBRATION_DIR, Rig, RigError, rig_from_toml


def is_default_rig(path: Path) -> bool:
    """Whether `path` is one of the rig files that ship with midi-dancer: in this installation's folder,
    or in the calibration/ folder of any midi-dancer checkout (another clone, another install's
    sources) under the name of a shipped rig."""
    folder = path.resolve().parent
    if folder == CALIBRATION_DIR.resolve():
        return True
    shipped = {p.name for p in CALIBRATION_DIR.glob("*.toml")}
    return path.name in shipped and folder.name == "calibration" and _is_checkout(folder.parent)


def _is_checkout(folder: Path) -> bool:
    """A midi-dancer source tree: its pyproject.toml names the project."""
    try:
        with open(folder / "pyproject.toml", encoding="utf-8", errors="replace") as handle:
            head = handle.read(4096)
    except OSError:
        return False
    return 'name = "midi-dancer"' in head


def refuse_default_rig(path: Path) -> None:
    """One line telling the user to copy a default rig before calibrating it."""
    if is_default_rig(path):
        raise RigError(f"{path} is a default rig: copy it to your own file first "
                       f"(`cp {path} my-rig.toml`, then `--rig my-rig.toml`)")


def edit_rig_file(path: Path, edit: Callable[[tomlkit.TOMLDocument], None]) -> Rig:
    """Apply `edit` to the rig file's document, check the result loads as a rig, then replace the file
    atomically (the old one kept as PATH.bak). Returns the new rig; nothing is written on any error."""
    refuse_default_rig(path)
    try:
        raw = path.read_bytes()
        text = raw.decode("utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise RigError(f"{path}: cannot read ({exc})") from None
    try:
        document = tomlkit.parse(text)
    except TOMLKitError as exc:
        raise RigError(f"{path}: not valid TOML ({exc})") from None
    edit(document)
    new_text = tomlkit.dumps(document)
    if "\r\n" in text:  # keys tomlkit adds end in "\n": keep the file's own line endings
        new_text = new_text.replace("\r\n", "\n").replace("\n", "\r\n")
    rig = rig_from_toml(new_text, str(path))  # a value that would make the file fail to load is refused here
    _replace_atomically(path, new_text.encode("utf-8"), raw)
    return rig


def set_joint_values(document: tomlkit.TOMLDocument, joint_name: str, values: Mapping[str, Any],
                     source: str = "<rig>") -> None:
    """Set keys of the `[[joints]]` table whose name is `joint_name` (new keys take its indentation)."""
    joints = document.get("joints")
    tables = [t for t in (joints or []) if isinstance(t, (Table, dict)) and str(t.get("name")) == joint_name]
    if len(tables) != 1:
        what = "no" if not tables else f"{len(tables)}"
        raise RigError(f"{source}: {what} [[joints]] table named {joint_name!r}")
    set_values(tables[0], values)


def set_values(table: Table, values: Mapping[str, Any]) -> None:
    """Set keys of one table, keeping each existing value's comment; new keys get its indentation."""
    indent = next((item.trivia.indent for _, item in table.value.body if hasattr(item, "trivia")), "")
    for key, value in values.items():
        if key in table:
            table[key] = value
        else:
            item = tomlkit.item(value)
            item.trivia.indent = indent
            table.add(key, item)


def _replace_atomically(path: Path, data: bytes, previous: bytes) -> None:
    """Keep `previous` as PATH.bak, then replace `path` with `data` — each in one step (written beside,
    flushed, renamed): a full disk leaves neither a half-written rig nor an empty .bak."""
    for target, content in ((path.with_name(path.name + ".bak"), previous), (path, data)):
        with replacing(target, RigError) as temporary, temporary.open("wb") as out:
            out.write(content)
            out.flush()
            os.fsync(out.fileno())
