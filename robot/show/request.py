"""What a show is asked to be — built at the command line's edge (robot/cli), so that nothing below it
reads an argparse namespace — and the style a name stands for."""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

from midi_dancer.errors import MidiDancerError
from midi_dancer.planner.inputs import read_text_file
from midi_dancer.planner.style import PRESETS, Style, StyleError, preset, style_from_toml

from ..rig import Rig


@dataclass(frozen=True)
class ShowRequest:
    """How the parts of a show are planned and run. Times in seconds."""

    port: str | None = None  # the real bus's serial port (None: each rig file's)
    sim: bool = False  # on the simulated bus (a simulator per rig, in a process of its own)
    physics: bool = False  # … the physical twin
    variant: int | None = None  # … drawn from this seed: a robot unlike its rig file (robot/sim/variant.py)
    faults: str | None = None  # the first rig's simulator's fault plan (docs/simulator.md)
    record: str | None = None  # FILE.npz for the simulator's 1 kHz truth (FILE-<rig>.npz for several)
    rigs: int = 1  # how many rigs perform together
    melody_track: str | None = None  # the track choice (None: automatic)
    rhythm_track: str | None = None
    stream: str | None = None  # "dense" or "profiled" (None: the rig file's)
    latency_compensation: bool = True  # send ahead by the rig's latency, make up for the servos' tracking
    audio_offset_s: float = 0.0  # the music later (+) or earlier than the motion
    hold: bool = False  # torque stays on at the end
    link: bool = False  # on an Ableton Link session's beat
    link_start_on_play: bool = True  # … starting when the session's transport starts (else: the next bar)
    progress: bool = False  # a progress line (the first rig's) on a terminal

    def record_path(self, rig: Rig) -> str | None:
        """The simulator's record for one rig: `record`, or with several rigs `record`-<rig name>.npz."""
        return record_path(self.record, rig, self.rigs)


def record_path(path: str | None, rig: Rig, rigs: int) -> str | None:
    """--record FILE.npz for one rig; FILE-<rig name>.npz each for several."""
    if not path or rigs == 1:
        return path
    p = Path(path)
    safe = re.sub(r"[^A-Za-z0-9_.-]", "_", rig.name)  # (a name is printable, but may hold spaces)
    return str(p.with_name(f"{p.stem}-{safe}{p.suffix}"))


def named_style(name: str) -> Style:
    """A preset by name, or a TOML style file."""
    if name in PRESETS:
        return preset(name)
    path = Path(name)
    if not path.exists():
        raise StyleError(f"{path}: no such style file (presets: {', '.join(PRESETS)})")
    return style_from_toml(read_text_file(path, StyleError), str(path))


def check_rigs(rigs: list[Rig], sim: bool) -> None:
    """Rigs that can share a show: each its own name (their reports and records) and, on real buses
    (not `sim`), each its own serial port — two controllers cannot share a bus."""
    names = [rig.name for rig in rigs]
    if len(set(names)) < len(names):
        raise MidiDancerError(f"two rigs are named {_repeated(names)!r}: give each rig file its own name")
    if sim:
        return
    ports = [str(Path(rig.port).resolve()) if rig.port.startswith("/") else rig.port for rig in rigs]
    if len(set(ports)) < len(ports):
        port = _repeated(ports)
        both = [rig.name for rig, p in zip(rigs, ports, strict=True) if p == port]
        raise MidiDancerError(f"rigs {' and '.join(both)} are both on {port}: one bus per rig (two controllers "
                              "cannot share a port)")


def _repeated(items: list[str]) -> str:
    return next(item for item in items if items.count(item) > 1)
