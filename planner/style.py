"""Style parameters: every parameter of the paper (Table 1) and of the spec's decisions, with units and ranges.

    style = preset("paper-a")                 # or "paper-b", "default", "calm"
    style = style_from_toml(text, "mine.toml")  # a TOML file: optional `base = "paper-a"`, then any keys
    text = style_to_toml(style)

Lengths are millimetres in the body frame (origin between the shoulders; x to the character's left,
y up, z forward), angles degrees, times beats. A wrong name or an out-of-range value raises
`StyleError` naming the key (and the file).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import tomlkit
from midi_dancer.errors import MidiDancerError

from .inputs import parse_toml, printable


class StyleError(MidiDancerError):
    """A style that cannot be used: names the file (if any) and the key."""


def _param(default: Any, unit: str, low: float, high: float, doc: str) -> Any:
    """A style field: default, unit, valid range [low, high] (for every component of a tuple), meaning."""
    return field(default=default, metadata={"unit": unit, "range": (low, high), "doc": doc})


def _choice(default: str, choices: tuple[str, ...], doc: str) -> Any:
    """A style field that names one of `choices`."""
    return field(default=default, metadata={"unit": "", "range": choices, "doc": doc, "choices": choices})


EASE = (0.0, 1.0)  # easing control point coordinates stay in [0, 1]


@dataclass(frozen=True)
class Style:
    """All parameters of the motion (see docs/motion.md for what each one does)."""

    # Segmentation (paper §4.2)
    weights: tuple[float, float, float, float] = _param(
        (1.0, 1.0, 1.0, 1.0), "", 0, 100, "w1–w4: end on beat/rest, octave range, beat density, length v")
    v: float = _param(2.0, "beats", 0.25, 64, "preferred segment length")
    max_segment_beats: float = _param(8.0, "beats", 0, 1000, "longest segment (0: no limit)")
    max_segment_notes: int = _param(32, "entries", 0, 10000, "longest segment (0: no limit; else >= 3)")
    segmentation: str = _choice("optimal", ("optimal", "paper"),
                                "the exact optimum of the objective, or the paper's interval DP (Fig. 2)")

    # Right hand: keys (§5.1–5.2)
    x_available: float = _param(300.0, "mm", 20, 1000, "width of one sweep of the right wrist")
    y_scale: float = _param(14.0, "mm/semitone", 0, 60, "Y_scale: height per semitone from the reference pitch")
    register: float = _param(
        1.0, "", 0, 1, "the height's reference pitch: 0 each segment's mean (the paper), 1 the whole melody's")
    sweep_centre: tuple[float, float] = _param(
        (-180.0, -100.0), "mm", -1000, 1000, "x, y of the centre of the sweep (the right shoulder's side)")
    plane_z: float = _param(300.0, "mm", 50, 800, "distance of the wrist's plane in front of the shoulders")
    reach_x: tuple[float, float] = _param((-480.0, 80.0), "mm", -1000, 1000, "right wrist's reach: x min, max")
    reach_y: tuple[float, float] = _param((-330.0, 200.0), "mm", -1000, 1000, "right wrist's reach: y min, max")

    # Right hand: trajectories (§5.3)
    smooth: float = _param(60.0, "mm", 0, 400, "distance between the two control points at a non-beat key")
    reflectance: float = _param(60.0, "%", 0, 100, "how far the outgoing control point is mirrored at a beat")
    l1: float = _param(60.0, "mm/beat", 0, 300, "L1: height of G1 above a beat key, per beat of the curve")
    l2: float = _param(50.0, "mm", 0, 300, "L2: distance of G2 from a beat key toward the previous key")
    l1_max_beats: float = _param(2.0, "beats", 0, 16, "L1 scales with the curve's length up to this (0: no cap)")
    motif: float = _param(1.0, "", 0, 1, "a repeated 8-note motif draws its first occurrence's shape (0: off)")
    settle: float = _param(
        50.0, "mm", 0, 200, "at a phrase's end the hands open this much, out and down, and the body calms (0: off)")
    hold_beats: float = _param(
        0.12, "beats", 0, 1, "the hand holds this long at a beat before it leaves (0: the paper)")
    handle_fraction: float = _param(
        0.6, "", 0, 2, "a control point is at most this fraction of its curve's chord from its key (0: no cap)")

    # Speed functions (§5.4): cubic easings (x1, y1, x2, y2), normalised time → fraction of arc length
    ease_to_beat: tuple[float, float, float, float] = _param(
        (0.15, 0.25, 0.7, 0.35), "", *EASE, "(a) into a beat: moves off, slows, speeds up, stops dead")
    ease_beat_to_beat: tuple[float, float, float, float] = _param(
        (0.3, 0.0, 0.7, 0.3), "", *EASE, "(a) from a beat into a beat: starts from rest")
    ease_after_beat: tuple[float, float, float, float] = _param(
        (0.3, 0.0, 0.55, 0.45), "", *EASE, "(c) after a beat into a non-beat: ease in, then uniform")

    # Left hand (§5.6.1)
    left_rest: tuple[float, float, float] = _param(
        (200.0, -280.0, 220.0), "mm", -1000, 1000, "left wrist's rest position")
    stretch: float = _param(150.0, "mm", 0, 400, "outward stretch on a note longer than `long_note`")
    long_note: float = _param(1.0, "beats", 0.25, 16, "a note longer than this stretches the left hand")
    lift: float = _param(70.0, "mm", 0, 300, "height of the piano-like lift on a staccato note")
    lift_full_beats: float = _param(1.0, "beats", 0.05, 16, "staccato notes shorter than this lift less")

    # Body and head (§5.6.2)
    swing: float = _param(7.0, "deg", 0, 45, "waist amplitude: the lean (or twist) of the sway")
    nod: float = _param(10.0, "deg", 0, 45, "head pitch amplitude (nod)")
    sway_min_beats: float = _param(1.0, "beats", 0, 16, "a beat note at least this long sways and nods")
    waist_motion: str = _choice("lean", ("lean", "twist"),
                                "the waist leans side to side (vl5 about z, the paper) or twists about the vertical")

    # Dancing the whole song (docs/motion.md): beyond the paper; the paper presets switch each one off.
    lead_switch_bars: int = _param(
        2, "bars", 0, 64, "the tune passes to another track that plays this many bars in a row (0: one track)")
    groove: float = _param(
        0.5, "", 0, 1, "size of the hands' motion where no lead plays but other tracks do (0: no groove)")
    groove_gap_beats: float = _param(
        4.0, "beats", 0.5, 64, "a rest of the lead at least this long is danced to the other tracks")
    body_rhythm: str = _choice("meter", ("meter", "long-notes"),
                               "sway and nod on every beat by metrical weight, or on long beat notes (the paper)")
    dynamics: float = _param(
        0.7, "", 0, 1, "loudness sizes the motion: the quietest passage is (1 − dynamics) of the loudest (0: off)")
    min_accent_s: float = _param(
        0.4, "s", 0, 2, "beats closer than this are accented every second beat or every bar (0: every beat)")
    left_pulse: float = _param(
        60.0, "mm", 0, 300, "the left hand marks the strong beats of bars with no long or staccato note (0: off)")
    breath: float = _param(8.0, "mm", 0, 50, "the wrists rise and fall this much while nothing sounds (0: still)")

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            _check(f, getattr(self, f.name))
        if sum(self.weights) <= 0:
            raise StyleError("weights: at least one of w1–w4 must be above 0")
        if self.max_segment_notes not in (0,) and self.max_segment_notes < 3:
            raise StyleError("max_segment_notes: must be 0 (no limit) or >= 3")
        for name in ("reach_x", "reach_y"):
            low, high = getattr(self, name)
            if not low < high:
                raise StyleError(f"{name}: min must be below max (got {low}, {high})")
        for name in ("ease_beat_to_beat", "ease_after_beat"):
            if getattr(self, name)[1] != 0:
                raise StyleError(f"{name}: y1 must be 0 (the curve after a beat starts from rest: the pause)")
        x1, y1, x2, y2 = self.ease_to_beat
        if x2 >= 1 or (1 - y2) / (1 - x2) < 1:
            raise StyleError("ease_to_beat: must arrive faster than its mean speed ((1 − y2) / (1 − x2) >= 1)")
        left_x = (-self.reach_x[1], -self.reach_x[0])  # the left wrist's reach mirrors the right's
        for label, (lx, ly) in {"left_rest": self.left_rest[:2],
                                "left_rest + stretch": (self.left_rest[0] + self.stretch, self.left_rest[1]),
                                "left_rest + lift": (self.left_rest[0], self.left_rest[1] + self.lift)}.items():
            if not (left_x[0] <= lx <= left_x[1] and self.reach_y[0] <= ly <= self.reach_y[1]):
                raise StyleError(f"{label}: ({lx:g}, {ly:g}) mm is outside the left wrist's reach "
                                 f"(x {left_x[0]:g}…{left_x[1]:g}, y {self.reach_y[0]:g}…{self.reach_y[1]:g})")
        x, y = self.sweep_centre
        half = self.x_available / 2
        if not (self.reach_x[0] <= x - half and x + half <= self.reach_x[1] and self.reach_y[0] < y < self.reach_y[1]):
            raise StyleError("sweep_centre / x_available: the sweep must lie inside reach_x and reach_y")

    def replace(self, **changes: Any) -> Style:
        return dataclasses.replace(self, **changes)


def _check(f: dataclasses.Field, value: Any) -> None:
    if "choices" in f.metadata:
        if value not in f.metadata["choices"]:
            raise StyleError(f"{f.name}: must be one of {', '.join(f.metadata['choices'])} "
                             f"(got {printable(repr(value))})")
        return
    low, high = f.metadata["range"]
    if isinstance(value, tuple) != isinstance(f.default, tuple):
        what = f"a list of {len(f.default)} numbers" if isinstance(f.default, tuple) else "one number"
        raise StyleError(f"{f.name}: must be {what} (got {printable(repr(value))})")
    values = value if isinstance(value, tuple) else (value,)
    unit = f" {f.metadata['unit']}" if f.metadata["unit"] else ""
    for v in values:
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise StyleError(f"{f.name}: must be a finite number (got {value!r})")
        if not low <= v <= high:
            raise StyleError(f"{f.name}: {v:g}{unit} is outside {low:g}…{high:g}{unit}")
    if isinstance(f.default, tuple) and len(value) != len(f.default):  # (a tuple: checked above)
        raise StyleError(f"{f.name}: must be a list of {len(f.default)} numbers (got {value!r})")
    if isinstance(f.default, int) and not isinstance(value, int):
        raise StyleError(f"{f.name}: must be a whole number (got {value!r})")


PAPER_ONLY = {"register": 0.0, "hold_beats": 0.0, "motif": 0.0, "settle": 0.0, "lead_switch_bars": 0, "groove": 0.0,
              "body_rhythm": "long-notes", "dynamics": 0.0, "min_accent_s": 0.0, "left_pulse": 0.0,
              "breath": 0.0}  # what the paper does not do: off
PAPER_EXACT = {"segmentation": "paper", "max_segment_beats": 0.0, "max_segment_notes": 0, "handle_fraction": 0.0,
               "l1_max_beats": 0.0}  # the paper's segmentation and curves, without the product's caps
PAPER_A = {"weights": (1.0, 1.0, 1.0, 1.0), "v": 2.0, "swing": 7.0, "nod": 10.0, "y_scale": 14.0,
           "smooth": 100.0, "reflectance": 100.0, "l1": 85.0, "l2": 50.0, **PAPER_ONLY, **PAPER_EXACT}
PAPER_B = {**PAPER_A, "y_scale": 3.0, "smooth": 11.0, "reflectance": 12.0, "l1": 26.0, "l2": 58.0}
# A first run on a new robot (docs/performing.md): the default's dance, smaller and slower — narrower
# sweeps, less height per semitone, longer segments, smaller accents and body, accents no closer than 0.8 s.
CALM = {"x_available": 120.0, "y_scale": 5.0, "v": 4.0, "l1": 25.0, "l2": 25.0, "smooth": 40.0, "swing": 4.0,
        "nod": 6.0, "min_accent_s": 0.8, "stretch": 90.0, "lift": 40.0, "left_pulse": 35.0, "settle": 30.0}
PRESETS: dict[str, dict[str, Any]] = {"default": {}, "calm": CALM, "paper-a": PAPER_A, "paper-b": PAPER_B}


def preset(name: str) -> Style:
    """A named style: `default` (tuned), `calm` (smaller and slower: a first run on a new robot), `paper-a`
    and `paper-b` (the paper's Table 1)."""
    if name not in PRESETS:
        raise StyleError(f"unknown style preset {name!r} (choose from {', '.join(PRESETS)})")
    return Style(**PRESETS[name])


def style_from_mapping(data: dict[str, Any], source: str | None = None) -> Style:
    """A style from plain data: optional `base` (a preset name), then any fields (lists for tuples)."""
    where = f"{source}: " if source else ""
    data = dict(data)
    base = data.pop("base", "default")
    if not isinstance(base, str):
        raise StyleError(f"{where}base: must be a preset name ({', '.join(PRESETS)}), got {base!r}")
    known = {f.name: f for f in dataclasses.fields(Style)}
    try:
        values = dict(PRESETS[base]) if base in PRESETS else None
        if values is None:
            raise StyleError(f"base: unknown preset {base!r} (choose from {', '.join(PRESETS)})")
        for key, value in data.items():
            if key not in known:
                raise StyleError(f"unknown style key {printable(key)!r}")
            values[key] = tuple(value) if isinstance(value, list) else value
        return Style(**values)
    except StyleError as exc:
        raise StyleError(f"{where}{exc}") from None


def style_from_toml(text: str, source: str | None = None) -> Style:
    """A style from the text of a TOML style file (`source` names it in errors)."""
    return style_from_mapping(parse_toml(text, source or "<style>", StyleError), source)


GROUPS = {"weights": "Segmentation (paper §4.2)", "x_available": "Right hand: keys (§5.1–5.2)",
          "smooth": "Right hand: trajectories (§5.3)",
          "ease_to_beat": "Speed functions (§5.4): cubic easings (x1, y1, x2, y2), time → share of the path",
          "left_rest": "Left hand (§5.6.1)", "swing": "Body and head (§5.6.2)",
          "lead_switch_bars": "Dancing the whole song (beyond the paper)"}  # a heading above each group's first key


def style_to_toml(style: Style, title: str | None = None) -> str:
    """The style as a TOML document with every key (tuples as lists), each with its unit, range and meaning
    as a comment, under `title` (a comment line) when given; `style_from_toml` reads it back."""
    document = tomlkit.document()
    if title:
        document.add(tomlkit.comment(title))
        document.add(tomlkit.comment("Lengths in mm (body frame: x to the character's left, y up, z forward), "
                                     "angles in degrees, times in beats unless a key says otherwise."))
    for f in dataclasses.fields(style):
        if f.name in GROUPS:
            document.add(tomlkit.nl())
            document.add(tomlkit.comment(GROUPS[f.name]))
        value = getattr(style, f.name)
        item = tomlkit.item(list(value) if isinstance(value, tuple) else value)
        item.comment(_key_comment(f))
        document.add(f.name, item)
    return tomlkit.dumps(document).lstrip("\n")


def _key_comment(f: dataclasses.Field) -> str:
    """`unit, range: meaning` for a style key, e.g. "mm, 20…1000: width of one sweep of the right wrist"."""
    meta = f.metadata
    if "choices" in meta:
        return f"{' | '.join(meta['choices'])}: {meta['doc']}"
    low, high = meta["range"]
    unit = f"{meta['unit']}, " if meta["unit"] else ""
    return f"{unit}{low:g}…{high:g}: {meta['doc']}"


def describe_parameters() -> list[dict[str, Any]]:
    """Every parameter with its default, unit, range (for a choice: `choices`) and meaning (for docs and
    `--help`)."""
    return [
        {"name": f.name, "default": f.default, "unit": f.metadata["unit"], "doc": f.metadata["doc"],
         **({"choices": f.metadata["choices"]} if "choices" in f.metadata else {"range": f.metadata["range"]})}
        for f in dataclasses.fields(Style)
    ]
