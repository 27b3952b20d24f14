"""The live engine: MIDI messages in, one safe goal per control period out. No I/O, no clock of its own.

    engine = LiveEngine(rig, style, LiveOptions(delay_s=0.5))
    engine.start(present_angles_rad)
    engine.feed(message, t_s)        # every message, timestamped on arrival (session seconds)
    ticks = engine.frame(t_s)        # once per control period, for the time the servos should be there

Time: a note arriving at t is drawn at t + lag — `lag_s` is the delay (`--delay`: the music is delayed
as much, so the audience sees and hears together) or, with no delay, the reaction time (`--lookahead 0`:
the wrist starts toward each new key at once and reaches it `reaction_s` after the note). Sway and nods
sit on the predicted beats as heard.

Each replan (a new melody note, else every `replan_s`) plans the current window (LivePlanner), turns it
into joint angles at the control rate up to `horizon_s` ahead (the offline retargeting: workspace scale,
IK, braking into beat stops), blends it in over `blend_s` from the motion already under way, and makes
it feasible from the present commanded state (robot.rig.feasibility, with the beat stops as anchors). Every
frame then passes one more limiter step from the last commanded state, so nothing — a replan, a flood of
notes, the input vanishing — can make a joint jump or leave its limits. Silence for `idle_s` (or no
melody yet) returns the robot to its rest pose.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import mido
import numpy as np
from midi_dancer.planner.motion.online import LivePlanner
from midi_dancer.planner.music.live_notes import NoteTracker, Split
from midi_dancer.planner.style import Style

from ..rig import Rig, angle_to_ticks
from ..rig.feasibility import limited_step, make_feasible, within_limits
from ..rig.feedforward import Compensation, compensation_for, model_offsets_rad
from ..rig.retarget import joint_limits, plan_angles
from .beats import LiveBeats, OnsetTempo

CLOCK_MESSAGES = ("clock", "start", "stop", "continue", "songpos")
REST_BLEND_S = 1.5  # going back to rest (silence) blends in this slowly


@dataclass(frozen=True)
class LiveOptions:
    delay_s: float = 0.0  # > 0: the --delay mode (music and motion both delayed by this)
    reaction_s: float = 0.15  # react mode (--lookahead 0): each key is reached this long after its note
    bpm: float | None = None  # the tempo when no MIDI clock runs (None: estimated from the onsets)
    idle_s: float = 4.0
    replan_s: float = 0.1
    horizon_s: float = 1.0
    max_blend_s: float = 0.1

    def __post_init__(self) -> None:
        if self.delay_s < 0 or not 0 < self.reaction_s <= 2.0:
            raise ValueError("delay must be >= 0 ms and reaction 1–2000 ms")

    @property
    def lag_s(self) -> float:
        """How long after a note arrives its motion is drawn."""
        return self.delay_s if self.delay_s > 0 else self.reaction_s

    @property
    def blend_s(self) -> float:
        return min(self.lag_s, self.max_blend_s)


@dataclass
class LiveStats:
    notes: int = 0
    melody_notes: int = 0
    clocks: int = 0  # MIDI clock messages
    replans: int = 0
    reflect_s: list[float] = field(default_factory=list)  # note-on arrival → the first frame reflecting it
    replan_cpu_s: list[float] = field(default_factory=list)  # how long each replan took (perf_counter)


class LiveEngine:
    def __init__(self, rig: Rig, style: Style | None = None, options: LiveOptions = LiveOptions(),
                 split: Split | None = None) -> None:
        self.rig, self.options = rig, options
        self.style = style or Style()
        self.dt = 1.0 / rig.control_hz
        self.joints = list(rig.joints)
        self.limits = joint_limits(self.joints)
        self.rest = np.radians([j.rest_deg for j in self.joints])
        self._zero = np.array([j.zero_tick for j in self.joints], dtype=np.float64)
        self._direction = np.array([j.direction for j in self.joints], dtype=np.float64)
        self._tick_limits = np.array([j.tick_limits() for j in self.joints]).T
        body_shift = options.delay_s - options.lag_s  # beats heard at +delay, drawn at +lag
        self.planner = LivePlanner(self.style, NoteTracker(split or Split()),
                                   LiveBeats(onsets=OnsetTempo(options.bpm)), body_shift)
        self.stats = LiveStats()
        self.position = self.rest.copy()
        self.step = np.zeros(len(self.joints))
        self._buffer = self.rest[:, None].copy()
        self._buffer_t0 = 0.0
        self._last_replan = -np.inf
        self.waiting_arrivals: list[float] = []  # arrivals of melody notes not yet in a plan
        self._planned: list[float] = []  # ... in a plan, not yet in a frame
        self.reflected: list[float] = []  # arrivals of the notes the last frame was the first to reflect
        self._idle = True
        # How the goals make up for the servos' tracking (`compensate`): each joint's goals its lead ahead
        # along its plan, followed by a limiter of their own (the planning state, `position` and `step`,
        # stays on the plan), moved by its friction offset the way it moves, or by the rig model's offsets
        # (rad, joints × the buffer's samples, worked out again with every replan).
        self.compensation = compensation_for(rig, compensate=False)
        self._offsets = np.zeros((len(self.joints), 1))

    def compensate(self, compensation: Compensation) -> str:
        """Goals compensated as `compensation` (robot/rig/feedforward.py `compensation_for(rig)`, as perform's
        are; live frames carry dense streaming's per-frame profile). Returns its name, as a report says it."""
        self.compensation = compensation
        self._update_offsets()
        return compensation.name

    @property
    def leads_s(self) -> np.ndarray:
        """How far ahead along its plan each joint's goals are taken (s)."""
        return self.compensation.leads_s

    def _update_offsets(self) -> None:
        """The model's offsets for the buffer (nothing to do without `model` compensation: none are used)."""
        if self.compensation.kind != "model":
            return
        if self._buffer.shape[1] >= 2:
            times = self._buffer_t0 + self.dt * np.arange(self._buffer.shape[1])
            self._offsets = model_offsets_rad(self.rig, times, self._buffer.T).T
        else:
            self._offsets = np.zeros_like(self._buffer)

    def start(self, angles_rad: np.ndarray, now_s: float = 0.0) -> None:
        """Begin from the present pose (rad per joint), at rest."""
        self.position = np.clip(np.asarray(angles_rad, dtype=np.float64), self.limits.low, self.limits.high)
        self.step = np.zeros(len(self.joints))
        self._buffer, self._buffer_t0 = self.position[:, None].copy(), now_s
        self._out_position, self._out_step = self.position.copy(), self.step.copy()
        self._update_offsets()

    # ---- input ------------------------------------------------------------------------------------------
    def feed(self, message: mido.Message, t_s: float) -> None:
        """One incoming message, timestamped on arrival (session seconds)."""
        if message.type in CLOCK_MESSAGES:
            self.stats.clocks += message.type == "clock"
            self.planner.beats.clock.feed(message.type, t_s, getattr(message, "pos", None))
            return
        note = self.planner.notes.feed(message, t_s)
        if note is None:
            return
        self.stats.notes += 1
        self.planner.beats.onsets.onset(t_s, note.beat_strength)
        if note.role == "melody":
            self.stats.melody_notes += 1
            self.waiting_arrivals.append(t_s)

    def all_notes_off(self, t_s: float) -> None:
        """The input is gone: end every sounding note (the robot then goes back to rest when idle)."""
        self.planner.notes.all_off(t_s)

    # ---- output -----------------------------------------------------------------------------------------
    def replan_due(self, t_s: float) -> bool:
        """For the frame at t_s: new melody notes wait to be planned, or the last replan is `replan_s` old."""
        return bool(self.waiting_arrivals) or t_s - self._last_replan >= self.options.replan_s

    def prepare(self, t_s: float) -> None:
        """Replan now, when one is due, for the frame at t_s (the next one): call between frames, so that
        frame needs no replan of its own — it goes out on time and reflects the notes that came before."""
        if self.replan_due(t_s):
            self._replan(t_s)

    def frame(self, t_s: float) -> np.ndarray:
        """The goal (ticks per rig joint) for session time t_s; call once per control period."""
        if self.replan_due(t_s):  # nobody prepared it (or notes came since): replan here, late
            self._replan(t_s)
        self.reflected, self._planned = self._planned, []
        self.stats.reflect_s.extend(t_s - a for a in self.reflected)
        k = int(round((t_s - self._buffer_t0) / self.dt))
        target = self._buffer[:, min(max(k, 0), self._buffer.shape[1] - 1)]
        self.step = limited_step(self.position, self.step, target, self.limits, self.dt)
        self.position = np.clip(self.position + self.step, self.limits.low, self.limits.high)
        out = self.position
        if self.leads_s.any():
            ahead = np.clip(k + np.rint(self.leads_s / self.dt).astype(np.int64), 0, self._buffer.shape[1] - 1)
            led = self._buffer[np.arange(len(ahead)), ahead]
            self._out_step = limited_step(self._out_position, self._out_step, led, self.limits, self.dt)
            self._out_position = out = np.clip(self._out_position + self._out_step, self.limits.low, self.limits.high)
            if self.compensation.kind == "model":  # (the tick clip below keeps every goal inside the limits)
                out = out + self._offsets[np.arange(len(ahead)), np.minimum(ahead, self._offsets.shape[1] - 1)]
        if self.compensation.friction_deg.any():  # (the tick clip below keeps every goal inside the limits)
            speed_dps = np.degrees((self._out_step if self.leads_s.any() else self.step) / self.dt)
            out = out + np.radians(self.compensation.friction_offsets_deg(speed_dps))
        ticks = angle_to_ticks(self._zero, self._direction, out)  # Joint.to_ticks, for all at once
        return np.clip(ticks, self._tick_limits[0], self._tick_limits[1])

    @property
    def idle(self) -> bool:
        return self._idle

    @property
    def notes_to_reflect(self) -> bool:
        """Notes are in the plan that no frame has reflected yet (the next frame is their first)."""
        return bool(self._planned)

    def _replan(self, t_s: float) -> None:
        began = time.perf_counter()
        self._plan_buffer(t_s)
        self.stats.replan_cpu_s.append(time.perf_counter() - began)

    def _plan_buffer(self, t_s: float) -> None:
        lag, dt = self.options.lag_s, self.dt
        drawn = t_s - lag
        self.planner.notes.expire(t_s)  # a lost note-off must not keep the robot dancing
        plan = self.planner.plan(t_s, drawn)
        last = self.planner.last_onset_s()
        sounding = any(n.role == "melody" for n in self.planner.notes.sounding())
        self._idle = plan is None or (not sounding and last is not None and t_s - last > self.options.idle_s)
        # Samples from the last frame (t − dt, the present commanded state) to the horizon.
        if self._idle:
            count, blend = int(round(REST_BLEND_S / dt)) + 2, REST_BLEND_S
        else:
            end = max(plan.duration_s, plan.last_key_s) + lag + 0.5
            count = int(np.clip(np.ceil((end - t_s) / dt), 2, self.options.horizon_s / dt)) + 1
            blend = self.options.blend_s
        times = t_s - dt + dt * np.arange(count)
        new = np.repeat(self.rest[:, None], count, axis=1)
        anchors = np.zeros(0, dtype=np.int64)
        if not self._idle:
            wanted, beats = plan_angles(plan, self.rig, times - lag)
            for i, joint in enumerate(self.joints):
                if joint.role in wanted:
                    new[i] = wanted[joint.role]
            anchors = np.rint((beats + lag - times[0]) / dt).astype(np.int64)
            anchors = anchors[(anchors > 1) & (anchors < count - 1)]
        old_index = np.clip(np.rint((times - self._buffer_t0) / dt).astype(np.int64), 0, self._buffer.shape[1] - 1)
        u = np.clip((times - t_s) / blend, 0.0, 1.0)
        w = u * u * (3 - 2 * u)
        q = (1 - w) * self._buffer[:, old_index] + w * new
        q[:, 0] = self.position
        if within_limits(q, self.limits, dt, self.step):  # often so (holds, small moves): nothing to do
            self._buffer = q
        else:
            self._buffer, _ = make_feasible(q, self.limits, dt, anchors, initial_step=self.step)
        self._buffer_t0 = float(times[0])
        self._update_offsets()
        self._last_replan = t_s
        self.stats.replans += 1
        self._planned.extend(self.waiting_arrivals)
        self.waiting_arrivals.clear()
