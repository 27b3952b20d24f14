"""The music front end on every real song present: ../shared/midi and Debian's openttd-openmsx.

Skips (with the reason) when neither folder exists; .ci/run installs openttd-openmsx.
"""

import json

import numpy as np
import pytest
from midi_dancer.planner.music import load_song, melody_of
from midi_dancer.planner.style import preset
from midi_dancer.robot.cli import main

from devtools.track_truth import MELODY_TRUTH, NO_TRUTH, available_songs, judge_choice, truth_songs

SONGS = available_songs()
needs_songs = pytest.mark.skipif(not SONGS, reason="no real MIDI songs on this machine (see tests/track_truth.py)")

# The automatic choice must stay at least this good (measured 29/30 on 2026-12-13; docs/benchmarks.md).
MIN_ACCURACY = 0.9


def test_every_truth_entry_is_a_known_file_or_excluded():
    assert not set(MELODY_TRUTH) & set(NO_TRUTH)
    for name in MELODY_TRUTH:
        assert name.endswith(".mid") and MELODY_TRUTH[name]


@needs_songs
@pytest.mark.parametrize("path", SONGS, ids=lambda p: p.name)
def test_song_loads_and_gives_a_valid_melody(path):
    song = load_song(path)
    assert song.duration_s > 0 and len(song.grid.seconds) > 0
    assert np.all(np.diff(song.grid.seconds) > 0)
    melody = melody_of(song)
    assert melody.note_count > 0
    assert np.all(np.diff(melody.onset_s) > 0) and np.all(melody.rhythm_beats > 0)
    assert not np.any(melody.is_beat & melody.is_rest)
    assert melody.beat_count > 0


@needs_songs
@pytest.mark.parametrize("path", SONGS, ids=lambda p: p.name)
def test_track_and_melody_commands_run(path, capsys):
    assert main(["tracks", str(path), "--json"]) == 0
    tracks = json.loads(capsys.readouterr().out)
    assert tracks["melody_track"] in [t["index"] for t in tracks["tracks"]]
    assert main(["melody", str(path), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["summary"]["notes"] > 0


PAPER_TEST_LIMIT = 300  # entries: above this the O(n³) paper method is left to bench/segment.py


@needs_songs
@pytest.mark.parametrize("path", SONGS, ids=lambda p: p.name)
def test_segment_command_runs(path, capsys):
    methods = ["optimal", "paper"] if len(melody_of(load_song(path))) <= PAPER_TEST_LIMIT else ["optimal"]
    scores = {}
    for method in methods:
        assert main(["segment", str(path), "--method", method, "--json"]) == 0
        data = json.loads(capsys.readouterr().out)
        assert sum(r["entries"] for r in data["segmentation"]) == data["entries"]
        scores[method] = data["mean_score"]
    assert scores["optimal"] <= scores.get("paper", 1.0) + 1e-9


@needs_songs
@pytest.mark.parametrize("path", SONGS, ids=lambda p: p.name)
def test_plan_holds_its_properties_and_plots(path, tmp_path, capsys):
    from tests.test_motion import check_plan_properties

    check_plan_properties(melody_of(load_song(path)), preset("default"))
    assert main(["plan", str(path), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["summary"]["keys"] > 0
    out = tmp_path / "plan.png"
    assert main(["plot", str(path), "-o", str(out), "--segments", "2"]) == 0
    assert out.stat().st_size > 10_000


@needs_songs
@pytest.mark.parametrize("path", SONGS, ids=lambda p: p.name)
def test_both_default_rigs_retarget_every_song(path):
    from midi_dancer.planner.motion import plan_motion
    from midi_dancer.robot.rig import load_rig
    from midi_dancer.robot.rig.retarget import retarget

    from tests.test_retarget import check_within_limits

    plan = plan_motion(melody_of(load_song(path)))
    for name in ("upper-body-8", "arm-torso-4"):
        rig = load_rig(name)
        trajectory, report = retarget(plan, rig)
        check_within_limits(rig, trajectory)
        assert report.worst_speed_ratio <= 1 + 1e-9 and report.samples == len(trajectory.times_s)


@needs_songs
def test_a_real_song_animates_to_a_readable_bvh():
    from midi_dancer.planner.character import animate, to_bvh
    from midi_dancer.planner.motion import plan_motion

    from tests.test_character import bvh_world_positions, parse_bvh

    path = SONGS[-1]
    plan = plan_motion(melody_of(load_song(path)))
    joints, values, _ = parse_bvh(to_bvh(animate(plan, fps=30)))
    assert len(values) == int(np.ceil(plan.duration_s * 30))
    positions, _ = bvh_world_positions(joints, values)
    assert np.all(np.isfinite(positions["r_wrist"]))


@pytest.mark.skipif(not truth_songs(), reason="no real songs with a written-down melody truth here")
def test_automatic_melody_choice_accuracy():
    results = [judge_choice(path) for path in truth_songs()]
    accuracy = sum(r["correct"] for r in results) / len(results)
    misses = [(r["file"], r["chosen"], r["truth"]) for r in results if not r["correct"]]
    assert accuracy >= MIN_ACCURACY, f"accuracy {accuracy:.2f}; misses: {misses}"
