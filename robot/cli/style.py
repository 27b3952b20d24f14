"""`midi-dancer style`: the style parameters, and a style as TOML to start a style file from."""

from __future__ import annotations

import argparse

from midi_dancer.planner.inputs import printable
from midi_dancer.planner.style import PRESETS, describe_parameters, style_to_toml

from .commands import summary
from .common import style_from_args
from .output import format_table, print_json


def register(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser("style", help=summary("style"))
    parser.add_argument("--dump", metavar="NAME|FILE.toml",
                        help=f"print every key of a preset ({', '.join(PRESETS)}) or style file as TOML")
    parser.add_argument("--json", action="store_true", help="the parameter list as JSON")
    parser.set_defaults(handler=run_style)


def run_style(args: argparse.Namespace) -> int:
    if args.dump:
        args.style = args.dump
        title = (f"midi-dancer style {args.dump!r}: each key's unit, range and meaning after it (docs/motion.md). A "
                 "style file may keep only the keys it changes, with `base = \"PRESET\"` for the rest.")
        print(style_to_toml(style_from_args(args), printable(title)), end="")
        return 0
    params = describe_parameters()
    if args.json:
        print_json({"presets": list(PRESETS), "parameters": [
            {**p, "default": list(p["default"]) if isinstance(p["default"], tuple) else p["default"],
             **({"choices": list(p["choices"])} if "choices" in p else {"range": list(p["range"])})}
            for p in params]})
        return 0
    rows = []
    for p in params:
        default = p["default"]
        shown = ", ".join(f"{v:g}" for v in default) if isinstance(default, tuple) else (
            default if isinstance(default, str) else f"{default:g}")
        allowed = " / ".join(p["choices"]) if "choices" in p else f"{p['range'][0]:g}…{p['range'][1]:g}"
        rows.append((p["name"], shown, p["unit"], allowed, p["doc"]))
    print(format_table(("name", "default", "unit", "range", "meaning"), rows))
    print(f"presets: {', '.join(PRESETS)}; start a style file with `midi-dancer style --dump default > mine.toml`")
    return 0
