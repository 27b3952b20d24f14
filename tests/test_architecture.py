"""The rooms of the house and what each may import (docs/architecture.md): read from the source, so a
new import that runs back up, or a circle, fails here."""

from __future__ import annotations

import ast
import sys
from pathlib import Path

if sys.version_info >= (3, 11):
    import tomllib
else:
    import tomli as tomllib

ROOT = Path(__file__).resolve().parents[1]

# Each room and the rooms it may import (besides itself). Lower rooms never import higher ones.
ROOMS: dict[str, set[str]] = {
    "top": set(),  # midi_dancer/errors.py: the base error and the exit codes, which every room may import
    "planner.base": set(),  # errors, inputs: what every planner room shares
    "planner.music": {"planner.base"},
    "planner.style": {"planner.base"},
    "planner.segment": {"planner.base", "planner.music"},
    "planner.motion": {"planner.base", "planner.music", "planner.segment", "planner.style"},
    "planner.character": {"planner.base", "planner.music", "planner.segment", "planner.style", "planner.motion"},
    "robot.dynamixel": set(),  # the Dynamixel vocabulary: the ground floor of robot/
    "robot.base": {"planner", "robot.dynamixel"},  # the process's base: deadlines, stop signals, output files
    "robot.rig": {"planner", "robot.dynamixel", "robot.base"},  # rig files, kinematics, retargeting, trajectories
    "robot.media": {"planner", "robot.dynamixel", "robot.base", "robot.rig"},  # plots, the render, sound files
    "robot.timing": {"planner", "robot.base"},  # shared time: timelines, the Link session
    "robot.bus": {"planner", "robot.dynamixel", "robot.base", "robot.rig"},
    "robot.sim": {"planner", "robot.dynamixel", "robot.base", "robot.rig"},  # beside the bus: neither imports the other
    "robot.midi": {"planner", "robot.base", "robot.rig", "robot.media"},  # ports, schedules, player, inboxes, MIDI clock
    "robot.safety": {"planner", "robot.dynamixel", "robot.base", "robot.rig", "robot.bus"},  # how every show starts,
    # runs (the one loop) and stops
    "robot.perform": {"planner", "robot.dynamixel", "robot.base", "robot.rig", "robot.bus", "robot.safety",
                      "robot.midi", "robot.timing"},
    "robot.live": {"planner", "robot.dynamixel", "robot.base", "robot.rig", "robot.bus", "robot.safety", "robot.midi",
                   "robot.timing"},
    # the show as a library: requests, parts, the session every show shares, several rigs together, the desk
    "robot.show": {"planner", "robot.dynamixel", "robot.base", "robot.rig", "robot.media", "robot.timing", "robot.bus",
                   "robot.sim", "robot.midi", "robot.safety", "robot.perform", "robot.live"},
    "robot.cli": {"planner", "robot.dynamixel", "robot.base", "robot.rig", "robot.media", "robot.timing", "robot.bus",
                  "robot.sim", "robot.midi", "robot.safety", "robot.perform", "robot.live", "robot.show"},
}
PLANNER_BASE = {"planner", "planner.errors", "planner.inputs"}


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def room_of(module: str) -> str:
    parts = module.split(".")
    if module == "errors":
        return "top"
    if parts[0] == "planner":
        return "planner.base" if module in PLANNER_BASE else ".".join(parts[:2])
    if len(parts) > 1 and (ROOT / "robot" / parts[1]).is_dir():
        return ".".join(parts[:2])
    return "robot.base"


def modules() -> dict[str, Path]:
    return {module_name(p): p for top in ("planner", "robot") for p in sorted((ROOT / top).rglob("*.py"))}


def imports_of(path: Path, known: set[str]) -> set[str]:
    """The project's modules that `path` imports (anywhere in it, lazy imports too)."""
    name = module_name(path)
    package = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[: len(package) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            elif node.module and node.module.startswith("midi_dancer."):
                target = node.module.removeprefix("midi_dancer.")
            else:
                assert (node.module or "").split(".")[0] not in ("planner", "robot"), f"{name}: import {node.module}"
                continue
            for alias in node.names:  # `from pkg import module` imports that module
                found.add(f"{target}.{alias.name}" if f"{target}.{alias.name}" in known else target)
        elif isinstance(node, ast.Import):
            for alias in node.names:
                assert alias.name.split(".")[0] not in ("planner", "robot"), f"{name}: import {alias.name}"
                if alias.name.startswith("midi_dancer."):
                    found.add(alias.name.removeprefix("midi_dancer."))
    return found - {name}


def graph() -> dict[str, set[str]]:
    found = modules()
    return {name: imports_of(path, set(found)) for name, path in found.items()}


def test_no_room_imports_a_room_above_it():
    upward = []
    for module, targets in graph().items():
        room = room_of(module)
        assert room in ROOMS, f"{module} is in no room: add its room to ROOMS and docs/architecture.md"
        allowed = ROOMS[room] | {room, "top"}
        for target in targets:
            target_room = room_of(target)
            if target_room not in allowed and target.split(".")[0] not in allowed:
                upward.append(f"{module} → {target}")
    assert upward == []


def test_no_module_imports_itself_through_a_circle():
    edges = graph()
    circles, state = [], {}

    def visit(module: str, path: list[str]) -> None:
        state[module] = "open"
        for target in sorted(edges.get(module, ())):
            if state.get(target) == "open":
                circles.append(" → ".join(path[path.index(target):] + [target]))
            elif target not in state:
                visit(target, path + [target])
        state[module] = "done"

    for module in sorted(edges):
        if module not in state:
            visit(module, [module])
    assert circles == []


def test_every_package_is_installed():
    listed = set(tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    packages = {"midi_dancer"} | {f"midi_dancer.{module_name(p.parent / '__init__.py')}"
                                  for top in ("planner", "robot") for p in (ROOT / top).rglob("__init__.py")}
    assert listed == packages


def test_the_dynamixel_vocabulary_is_stated_once():
    # Baud tables, IDs, addresses, units, bits: only in robot/dynamixel/ (the audit found baud tables in 4
    # places, MAX_ID twice, addresses in 3 modules beside the named table, units and bits twice each).
    vocabulary = {name for module in ("protocol", "control_table", "models", "heartbeat")
                  for node in ast.parse((ROOT / "robot" / "dynamixel" / f"{module}.py").read_text()).body
                  if isinstance(node, ast.Assign)
                  for target in node.targets for name in _names(target) if name.isupper()}
    numbers = {57600, 4_000_000, 252, 0.229, 214.577}  # a baud rate, the largest ID, the velocity and accel units
    stray = []
    for top in ("planner", "robot"):
        for path in (ROOT / top).rglob("*.py"):
            if "dynamixel" in path.parts:
                continue
            tree = ast.parse(path.read_text())
            for node in tree.body:
                if isinstance(node, ast.Assign):
                    stray += [f"{path.name}: {name} =" for t in node.targets for name in _names(t) if name in vocabulary]
            stray += [f"{path.name}:{node.lineno}: {node.value}" for node in ast.walk(tree)
                      if isinstance(node, ast.Constant) and type(node.value) in (int, float) and node.value in numbers]
    assert stray == []


def _names(target: ast.expr) -> list[str]:
    if isinstance(target, ast.Name):
        return [target.id]
    if isinstance(target, ast.Tuple):
        return [n for element in target.elts for n in _names(element)]
    return []
