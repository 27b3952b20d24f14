"""Which track carries the melody, per real song — the truth the automatic track choice is measured on.

Decided by reading each file's data (track names, GM programs, register, texture and how the tracks
relate), not by listening: these machines have no sound. A set lists every track that is an acceptable
melody (doubled parts, or a tune that passes between instruments). Files with no single melody are left
out and say why. Songs live outside the project: ../shared/midi (development copies) and Debian's
openttd-openmsx package.
"""

from __future__ import annotations

import os
from pathlib import Path

SHARED_MIDI = Path(os.environ.get("MIDI_DANCER_SHARED_MIDI", Path(__file__).resolve().parents[2] / "shared" / "midi"))
OPENMSX = Path(os.environ.get("MIDI_DANCER_OPENMSX", "/usr/share/games/openttd/baseset/openmsx"))

# file name → acceptable melody track indexes
MELODY_TRUTH: dict[str, frozenset[int]] = {
    # ../shared/midi (music21 corpus exports)
    "bach__bwv66.6.mid": frozenset({1}),  # Soprano of a 4-voice chorale
    "essenFolksong__altdeu10.mid": frozenset({1}),  # melody only
    "joplin__maple_leaf_rag.mid": frozenset({1}),  # right-hand staff
    "leadSheet__fosterBrownHair_arranged.mid": frozenset({1}),  # Flute; guitar plays the chords
    "mozart__k545.mid": frozenset({1}),  # right hand
    "ryansMammoth__ArkansasTravellerReel_arranged.mid": frozenset({1}),  # fiddle tune, melody only
    # openttd-openmsx (General MIDI arrangements)
    "5432gone_redfarn.mid": frozenset({2}),  # piano right hand over voice pads (Alto is chords)
    "be_sharp_bw_redfarn.mid": frozenset({1}),  # Electric Guitar lead
    "boogi_marabi_redfarn.mid": frozenset({1}),  # Flute
    "busy_schedule.mid": frozenset({7}),  # alto sax line
    "careless_perc_redfarn.mid": frozenset({1, 2}),  # the two piano tracks are identical
    "city_blues_redfarn.mid": frozenset({1, 2}),  # tune shared by piano and guitar
    "coconut_run2.mid": frozenset({3, 5}),  # xylophone line, doubled by track 5
    "harp_harmony.mid": frozenset({4, 5}),  # harp and strings carry the tune
    "keep_on_rolling.mid": frozenset({1, 4}),  # trumpet / alto sax lead
    "midnight_snow_run.mid": frozenset({3}),  # ocarina, most of the song
    "mighty_giant_run.mid": frozenset({6}),  # flute
    "moo_redfarn.mid": frozenset({2}),  # the only pitched track
    "mosey_along_redfarn.mid": frozenset({1, 2}),  # piano tune, upper piano doubles
    "no_work_song_redfarn.mid": frozenset({1, 2}),  # keyboards share the tune
    "relax_song.mid": frozenset({3}),  # whistle, throughout
    "say_what_redfarn.mid": frozenset({1}),  # upper piano; track 2 is bass and chords
    "slow_neasy_redfarn.mid": frozenset({1}),  # upper piano
    "the_fast_route.mid": frozenset({2, 3}),  # high piano and baritone sax trade the tune
    "the_hobo_redfarn.mid": frozenset({1, 2}),  # piano and guitar share the tune
    "train_filled_with_cash.mid": frozenset({1}),  # trumpet
    "ttsong_iii_imuh3.mid": frozenset({1, 4}),  # synth lead and trumpet
    "tttheme2.mid": frozenset({5, 6, 8}),  # the saxophones (5, 6, 8 play the tune together)
    "ultimate_run.mid": frozenset({3}),  # synth lead
    "wood_whistles.mid": frozenset({3}),  # flute
}

# Left out of the figure, with the reason.
NO_TRUTH: dict[str, str] = {
    "run_for_your_life.mid": "its conductor track is named '... (utan nå melodi)': 'without any melody'",
    "chemistry_lab.mid": "short riffs in turn, no track carries a tune",
    "chuggachugga.mid": "riffs and effects; no clear melody track",
    "flying_scotsman.mid": "riff-based; the tune moves between guitar and synth",
    "linns_basket.mid": "the tune passes between strings, ensemble and flute",
    "modern_motion.mid": "the tune passes between piano, brass and organ",
    "ttsong_iv_imuh3.mid": "three upper parts of equal weight",
}


def available_songs() -> list[Path]:
    """Every real song present on this machine (sorted), from both places."""
    found = []
    for folder in (SHARED_MIDI, OPENMSX):
        if folder.is_dir():
            found.extend(sorted(folder.glob("*.mid")))
    return found


def truth_songs() -> list[Path]:
    """The available songs that have a written-down melody truth."""
    return [p for p in available_songs() if p.name in MELODY_TRUTH]


def judge_choice(path: Path) -> dict:
    """Load a song, let the automatic choice pick its melody track, and compare it with the truth."""
    from midi_dancer.planner.music import load_song, pick_tracks

    song = load_song(path)
    track, _, roles = pick_tracks(song)
    truth = MELODY_TRUTH[path.name]
    return {
        "file": path.name,
        "chosen": track.index,
        "truth": sorted(truth),
        "correct": track.index in truth,
        "tracks_with_notes": len(roles),
    }
