"""Style parameters: presets, validation with one-line errors naming the key, TOML round trip."""

import pytest
from midi_dancer.planner.style import (
    PRESETS,
    Style,
    StyleError,
    describe_parameters,
    preset,
    style_from_mapping,
    style_from_toml,
    style_to_toml,
)
from midi_dancer.robot.cli import main


def test_presets_are_the_papers_table_1():
    a, b = preset("paper-a"), preset("paper-b")
    assert (a.weights, a.v, a.swing, a.nod, a.y_scale, a.smooth, a.reflectance, a.l1, a.l2) == (
        (1, 1, 1, 1), 2, 7, 10, 14, 100, 100, 85, 50)
    assert (b.y_scale, b.smooth, b.reflectance, b.l1, b.l2) == (3, 11, 12, 26, 58)
    assert preset("default") == Style()


@pytest.mark.parametrize("name", list(PRESETS))
def test_toml_round_trip(name):
    style = preset(name)
    assert style_from_toml(style_to_toml(style)) == style


def test_a_file_may_name_a_base_and_change_some_keys():
    style = style_from_toml('base = "paper-b"\nsmooth = 42\nsweep_centre = [-150, -80]\n', "mine.toml")
    assert style.smooth == 42 and style.l1 == 26 and style.sweep_centre == (-150, -80)


@pytest.mark.parametrize("data, message", [
    ({"smoth": 3}, "mine.toml: unknown style key 'smoth'"),
    ({"smooth": -1}, "mine.toml: smooth: -1 mm is outside 0…400 mm"),
    ({"reflectance": 120}, "reflectance: 120 % is outside 0…100 %"),
    ({"weights": [1, 1, 1]}, "weights: must be a list of 4 numbers"),
    ({"swing": "lots"}, "swing: must be a finite number"),
    ({"base": "paper-c"}, "base: unknown preset 'paper-c'"),
    ({"reach_y": [100, -100]}, "reach_y: min must be below max"),
    ({"x_available": 900}, "the sweep must lie inside reach_x"),
    ({"ease_after_beat": [0.3, 0.2, 0.5, 0.5]}, "ease_after_beat: y1 must be 0"),
    ({"ease_to_beat": [0.2, 0.2, 0.5, 0.8]}, "ease_to_beat: must arrive faster"),
    ({"stretch": 400}, "left_rest + stretch"),
    ({"max_segment_notes": 2}, "max_segment_notes: must be 0 (no limit) or >= 3"),
])
def test_bad_values_name_the_key(data, message):
    with pytest.raises(StyleError) as caught:
        style_from_mapping(data, "mine.toml")
    assert message in str(caught.value) and "\n" not in str(caught.value)


def test_invalid_toml():
    with pytest.raises(StyleError, match="x.toml: not valid TOML"):
        style_from_toml("smooth = = 3", "x.toml")


def test_every_parameter_is_described():
    params = describe_parameters()
    assert {p["name"] for p in params} >= {"weights", "v", "swing", "nod", "y_scale", "smooth", "reflectance", "l1",
                                           "l2", "x_available"}
    numeric = [p for p in params if "choices" not in p]
    assert all(p["doc"] and p["range"][0] <= p["range"][1] for p in numeric)
    choices = {p["name"]: p["choices"] for p in params if "choices" in p}
    assert choices == {"waist_motion": ("lean", "twist"), "body_rhythm": ("meter", "long-notes"),
                       "segmentation": ("optimal", "paper")}
    assert all(p["doc"] and p["default"] in p["choices"] for p in params if "choices" in p)


def test_style_file_from_the_cli(tmp_path, capsys):
    good = tmp_path / "mine.toml"
    good.write_text('base = "paper-a"\nswing = 0\n')
    assert main(["plan", "--style", str(good), "--json"]) == 0
    bad = tmp_path / "bad.toml"
    bad.write_text("nod = 99\n")
    capsys.readouterr()
    assert main(["plan", "--style", str(bad)]) == 2
    assert capsys.readouterr().err.strip() == f"midi-dancer: error: {bad}: nod: 99 deg is outside 0…45 deg"
    assert main(["plan", "--style", "nope"]) == 2


def test_docs_list_every_parameter_with_its_default():
    from pathlib import Path

    text = (Path(__file__).resolve().parents[1] / "docs" / "motion.md").read_text()
    for p in describe_parameters():
        assert f"| `{p['name']}` |" in text, f"docs/motion.md does not list {p['name']}"


def test_style_command_lists_and_dumps_a_style_that_reads_back(tmp_path, capsys):
    import json

    from midi_dancer.planner.style import preset, style_from_toml

    assert main(["style"]) == 0
    listing = capsys.readouterr().out
    assert all(p["name"] in listing for p in describe_parameters())
    assert main(["style", "--json"]) == 0
    assert {p["name"] for p in json.loads(capsys.readouterr().out)["parameters"]} == {
        p["name"] for p in describe_parameters()}
    assert main(["style", "--dump", "paper-a"]) == 0
    dumped = capsys.readouterr().out
    assert style_from_toml(dumped, "dump.toml") == preset("paper-a")
    mine = tmp_path / "mine.toml"
    mine.write_text(dumped.replace("swing = 7.0", "swing = 3.0"))
    assert main(["style", "--dump", str(mine)]) == 0
    assert style_from_toml(capsys.readouterr().out) == preset("paper-a").replace(swing=3.0)
    assert main(["style", "--dump", "nosuch"]) == 2
    assert "no such style file" in capsys.readouterr().err


def test_version_and_plot_say_what_they_are(tmp_path, capsys):
    from midi_dancer import __version__

    assert main(["--version"]) == 0
    assert f"midi-dancer {__version__}" in capsys.readouterr().out
    out = tmp_path / "p.png"
    assert main(["plot", "-o", str(out), "--segments", "2"]) == 0
    said = capsys.readouterr().out
    assert f"wrote {out}: 0.0–" in said and ", segments 1–2 of " in said and out.exists()


def test_the_console_answers_version_without_importing_the_commands():
    """`midi-dancer --version` says what `main` says, before the ~1 s of the commands' imports."""
    import subprocess
    import sys

    from midi_dancer import __version__

    code = ("import sys; sys.argv = ['midi-dancer', '--version']; from midi_dancer.robot.cli import console; "
            "rc = console(); print(rc, 'midi_dancer.robot.cli.command' in sys.modules, 'numpy' in sys.modules)")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert run.stdout.splitlines() == [f"midi-dancer {__version__}", "0 False False"], run.stderr


def modules_after(argv: list[str]) -> tuple[str, set[str]]:
    """(stdout, the midi_dancer.robot.cli modules and numpy imported) of `midi-dancer ARGV` in a fresh
    interpreter."""
    import subprocess
    import sys

    code = (f"import sys; sys.argv = ['midi-dancer', *{argv!r}]; from midi_dancer.robot.cli import console\n"
            "try:\n    rc = console()\nexcept SystemExit as done:\n    rc = done.code\n"
            "print('MODULES', *sorted(m for m in sys.modules if m.startswith('midi_dancer.robot.cli.') "
            "or m == 'numpy'))")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    out, _, modules = run.stdout.rpartition("MODULES")
    return out, set(modules.split())


def test_help_lists_every_command_without_importing_any():
    from midi_dancer.robot.cli.commands import COMMANDS

    out, modules = modules_after(["--help"])
    for name, (_, line) in COMMANDS.items():
        assert f"    {name}" in out and line.split()[0] in out, name
    assert modules == {"midi_dancer.robot.cli.command", "midi_dancer.robot.cli.commands"}  # no numpy either


def test_a_command_imports_only_its_own_module():
    from midi_dancer.robot.cli.commands import command_modules

    out, modules = modules_after(["tracks"])
    assert "melody" in out  # the bundled song's tracks, with their roles
    imported = {m.rsplit(".", 1)[1] for m in modules if m != "numpy"}
    assert "music" in imported and not imported & (set(command_modules()) - {"music"}), imported


def test_the_command_table_is_what_the_modules_register():
    """robot/cli/commands.py names, for each command, the module that registers it, in --help's order."""
    from importlib import import_module

    from midi_dancer.robot.cli.command import build_parser
    from midi_dancer.robot.cli.commands import COMMANDS, command_modules, command_parser

    every = build_parser()._subparsers._group_actions[0].choices  # type: ignore[union-attr]
    assert list(every) == list(COMMANDS)
    for module in command_modules():
        alone = command_parser([import_module(f"midi_dancer.robot.cli.{module}")])
        registered = alone._subparsers._group_actions[0].choices  # type: ignore[union-attr]
        assert sorted(registered) == sorted(n for n, (m, _) in COMMANDS.items() if m == module), module
