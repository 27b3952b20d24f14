"""Several robots in one show, each on its own bus with its own safety: one thread a rig, and one rig
stopping — a safety stop, a failure before it moved — stops the others the safe way (they ramp to rest,
as on Ctrl-C)."""

from __future__ import annotations

import threading
from collections.abc import Callable, Sequence
from typing import Any

from midi_dancer.errors import MidiDancerError

from ..safety import PerformanceStopped, StopRequest

Outcome = tuple[Any, MidiDancerError | None]  # (the show's report or None, how it failed or None)


def attempt(show: Callable[[], Any]) -> Outcome:
    """Run a show: (its report, None); after a safety stop (the report of the part performed, the
    stop); after a failure before anything moved (None, the error)."""
    try:
        return show(), None
    except PerformanceStopped as stopped:
        return stopped.report, stopped
    except MidiDancerError as error:
        return None, error


def run_together(shows: Sequence[Callable[[], Any]], stop: threading.Event,
                 names: Sequence[str] | None = None) -> list[Outcome]:
    """Run every show on a thread of its own; each returns its report or raises (PerformanceStopped with
    the report of the part performed, or another MidiDancerError before anything moved). The first to
    fail sets `stop` — without counting as a second Ctrl-C: the others ramp to rest, they are not cut
    off; their reports say which rig (`names`) stopped them — and every outcome is returned in the
    shows' order once all have ended."""
    outcomes: list[Outcome] = [(None, None)] * len(shows)
    names = list(names) if names is not None else [f"rig {i + 1}" for i in range(len(shows))]

    def stop_the_others(i: int) -> None:
        reason = f"stopped because {names[i]} stopped"
        if isinstance(stop, StopRequest):
            stop.ask(reason)
        else:
            stop.set()

    def run(i: int, show: Callable[[], Any]) -> None:
        try:
            outcomes[i] = attempt(show)
        except BaseException as exc:  # noqa: BLE001 - a bug in one rig's thread still stops the show
            outcomes[i] = (None, MidiDancerError(f"{type(exc).__name__}: {exc}"))
        if outcomes[i][1] is not None:
            stop_the_others(i)

    threads = [threading.Thread(target=run, args=(i, show), name=f"rig-{i + 1}", daemon=True)
               for i, show in enumerate(shows)]
    for thread in threads:
        thread.start()
    for thread in threads:
        while thread.is_alive():  # joined in steps: Ctrl-C reaches the main thread's handler meanwhile
            thread.join(timeout=0.1)
    return outcomes


def first_failure(outcomes: Sequence[Outcome]) -> MidiDancerError | None:
    """The failure to exit with: a safety stop before any other failure, else the first failure."""
    failures = [failure for _, failure in outcomes if failure is not None]
    stops = [f for f in failures if isinstance(f, PerformanceStopped)]
    return (stops or failures or [None])[0]
