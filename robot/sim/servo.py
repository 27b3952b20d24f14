"""One simulated X-series servo: its control table, access rules, profile generator and motor dynamics.

Time advances in steps of `STEP_S` (1 ms) through `advance(now_s)`. Units inside: ticks and seconds.
- Profile generator (e-manual "Profile Velocity / Acceleration"): Profile Velocity 0 = step; Profile
  Acceleration 0 = rectangular; otherwise trapezoidal (triangular when the move is too short).
  Velocity-based: PV in 0.229 rpm, PA in 214.577 rev/min² (so t1 = 64·PV/PA ms). Time-based (Drive
  Mode bit 2): PV = total time t3 in ms, PA = acceleration time t1 in ms, clamped to t3/2; the peak
  speed is Δ/(t3 − t1). A new goal mid-move starts the new profile from the current velocity. Its
  output is Position/Velocity Trajectory.
- A goal takes effect `dead_time_s` after it is written (firmware processing, `DEAD_TIME_S`); the
  motor follows the trajectory with a first-order lag (`MOTOR_LAG_S`) and never faster than the
  model's no-load speed.
- Bus Watchdog, Hardware Error Status with Shutdown, the Alert flag, a temperature that rises with
  effort, Realtime Tick, Moving and Moving Status.
- With the physical twin (`physical`, robot/sim/twin.py) the lag is replaced: the firmware's position PID
  and feed-forward (robot/dynamixel/motor.py) turn the trajectory into a PWM, and the twin moves the shaft by
  the motor's torque against the rig's inertia, gravity and friction (`moved_by_physics`). Present Load /
  Current and Present PWM then come from the motor; an output held saturated for `OVERLOAD_S` is an
  overload (Hardware Error Status bit 5).
"""

from __future__ import annotations

import math

from ..dynamixel import protocol as p
from ..dynamixel.control_table import (
    ACCELERATION_UNIT_RPM2,
    OVERHEATING,
    OVERLOAD,
    POSITION_MODE,
    TIME_BASED_PROFILE,
    VELOCITY_UNIT_RPM,
    VOLTAGE_ERROR,
    WATCHDOG_TRIPPED,
    WATCHDOG_UNIT_S,
    ModelTable,
)
from ..dynamixel.models import TICKS_PER_REV, ServoModel
from ..dynamixel.motor import Motor, PositionController

STEP_S = 0.001
MOTOR_LAG_S = 0.006  # time constant of the motor following the profile
DEAD_TIME_S = 0.002  # from a Goal Position write to the start of the move (firmware processing)
AMBIENT_C = 25.0
HEAT_PER_EFFORT_C_S = 0.5  # °C/s at full effort (about +60 °C at equilibrium)
COOLING_S = 120.0  # thermal time constant
IN_POSITION_TICKS = 2
FOLLOWING_ERROR_TICKS = 128
OVERLOAD_S = 1.0  # the twin: an output saturated this long is an overload (the firmware's time is not published)



def ticks_per_s(velocity_units: float) -> float:
    return velocity_units * VELOCITY_UNIT_RPM * TICKS_PER_REV / 60.0


def ticks_per_s2(accel_units: float) -> float:
    return accel_units * ACCELERATION_UNIT_RPM2 * TICKS_PER_REV / 3600.0


class SimServo:
    """A servo with a control table in memory and physics behind it."""

    def __init__(self, table: ModelTable, spec: ServoModel, servo_id: int, position_ticks: float = 2048.0,
                 baud_index: int = 1) -> None:
        self.table, self.spec = table, spec
        self.memory = bytearray(table.size)
        self._values: dict[str, int] = {}  # decoded items, by name: stepping reads a few every millisecond
        self._defaults()
        self.set("id", servo_id)
        self.set("baud_rate", baud_index)
        self.motor = float(position_ticks)  # true shaft position, ticks
        self.motor_velocity = 0.0  # ticks/s
        self.blocked = False  # the shaft is held where it is (a person, a cable: fault `block`)
        self.traj = float(position_ticks)
        self.traj_velocity = 0.0
        self.goal = float(position_ticks)
        self.move_speed = math.inf  # ticks/s of the current profile
        self.move_accel = math.inf  # ticks/s²
        self.profile_type = 0  # Moving Status bits 4–5
        self.temperature = AMBIENT_C
        self.voltage_sag_01v = 0
        self.time_s = 0.0
        self.last_packet_s = 0.0
        self.registered: tuple[int, bytes] | None = None
        self.hand_position: float | None = None  # torque off: someone moves the joint by hand
        self.dead_time_s = DEAD_TIME_S
        self._pending_goal: tuple[float, float] | None = None  # (start time s, goal ticks)
        self.motor_model: Motor | None = None  # set by the physical twin, which then moves the shaft
        self.drive_pwm = 0.0  # the firmware's output, −885…885 (physical)
        self.shaft_torque_nm = 0.0  # the motor's torque at the output shaft (physical)
        self.controller = PositionController()
        self._saturated_s = 0.0
        self._load = 0.0
        self._sync_present()

    # ---- memory -------------------------------------------------------------------------------
    def _defaults(self, keep_eeprom: bool = False, keep: tuple[str, ...] = ()) -> None:
        saved = {name: self.get(name) for name in keep}
        for item in self.table.items:
            if keep_eeprom and item.eeprom:
                continue
            self._store(item.address, item.size, item.default, item.signed)
        self._store(144, 2, self.table.nominal_voltage_01v)
        for name, value in saved.items():
            self.set(name, value)

    def _put(self, address: int, size: int, value: int, signed: bool) -> None:
        self.memory[address : address + size] = int(value).to_bytes(size, "little", signed=signed)

    def _store(self, address: int, size: int, value: int, signed: bool = False) -> None:
        """Write by address (which items it covers is not looked up: every decoded item is dropped)."""
        self._put(address, size, value, signed)
        self._values.clear()

    def get(self, name: str) -> int:
        value = self._values.get(name)
        if value is None:
            item = self.table.item(name)
            value = int.from_bytes(self.memory[item.address : item.address + item.size], "little", signed=item.signed)
            self._values[name] = value
        return value

    def set(self, name: str, value: int) -> None:
        item = self.table.item(name)
        self._put(item.address, item.size, value, item.signed)
        self._values[name] = int(value)

    @property
    def physical(self) -> bool:
        """The physical twin (robot/sim/twin.py) moves this servo's shaft."""
        return self.motor_model is not None

    @property
    def servo_id(self) -> int:
        return self.get("id")

    @property
    def torque(self) -> bool:
        return self.get("torque_enable") == 1

    @property
    def hardware_error(self) -> int:
        return self.get("hardware_error_status")

    def status_error(self, error: int = 0) -> int:
        """The ERR byte of a reply: the error number, plus the Alert flag while a hardware error stands."""
        return error | (p.ALERT if self.hardware_error else 0)

    # ---- instructions ---------------------------------------------------------------------------
    def read(self, address: int, length: int) -> tuple[int, bytes]:
        if length < 1 or address < 0 or address + length > len(self.memory):
            return p.ACCESS, b""
        return 0, bytes(self.memory[address : address + length])

    def check_write(self, address: int, data: bytes) -> int:
        """The error a write would get (0 if it is allowed), without applying it."""
        end = address + len(data)
        if not data or address < 0 or end > len(self.memory):
            return p.ACCESS
        position = address
        while position < end:
            item = self.table.at(position)
            if item is None:
                covering = [i for i in self.table.items if i.address < position < i.address + i.size]
                return p.DATA_LENGTH if covering else p.ACCESS
            if position + item.size > end:
                return p.DATA_LENGTH
            if not item.writable or (item.eeprom and self.torque):
                return p.ACCESS
            value = int.from_bytes(data[position - address : position - address + item.size], "little",
                                   signed=item.signed)
            if not item.low <= value <= item.high:
                return p.DATA_RANGE
            if item.name == "operating_mode" and value not in self.table.operating_modes:
                return p.DATA_RANGE
            tripped = self.get("bus_watchdog") == WATCHDOG_TRIPPED
            if item.name in ("goal_position", "goal_velocity", "goal_pwm") and tripped:
                return p.DATA_RANGE
            if item.name == "goal_position" and self.get("operating_mode") == POSITION_MODE and not (
                self.get("min_position_limit") <= value <= self.get("max_position_limit")
            ):
                return p.DATA_LIMIT
            if item.name == "torque_enable" and value == 1 and self.hardware_error & self.get("shutdown"):
                return p.RESULT_FAIL
            position += item.size
        return 0

    def write(self, address: int, data: bytes) -> int:
        """Apply a write (all or nothing); returns the error number (0 = done)."""
        error = self.check_write(address, data)
        if error:
            return error
        before_torque = self.torque
        self.memory[address : address + len(data)] = data
        self._values.clear()
        touched = {i.name for i in self.table.items if address <= i.address < address + len(data)}
        if "torque_enable" in touched and self.torque and not before_torque:
            self.goal = self.traj = self.motor  # torque on holds where the joint is
            self.traj_velocity = 0.0
            self.controller.reset()
            self.set("goal_position", round(self.motor))
            self.last_packet_s = self.time_s
        if "goal_position" in touched:
            if self.dead_time_s > 0:
                self._pending_goal = (self.time_s + self.dead_time_s, float(self.get("goal_position")))
            else:
                self._start_profile(self.get("goal_position"))
        self._sync_present()
        return 0

    def reboot(self) -> None:
        """RAM back to defaults (EEPROM kept), errors cleared, torque off; the shaft stays where it is."""
        self._defaults(keep_eeprom=True)
        self.goal = self.traj = self.motor
        self.traj_velocity = 0.0
        self.registered = None
        self._pending_goal = None
        self._sync_present()

    def factory_reset(self, mode: int) -> int:
        """0xFF: everything; 0x01: all but ID; 0x02: all but ID and baud rate."""
        if mode not in (0x01, 0x02, 0xFF):
            return p.DATA_RANGE
        keep = {0xFF: (), 0x01: ("id",), 0x02: ("id", "baud_rate")}[mode]
        self._defaults(keep=keep)
        self.reboot()
        return 0

    def clear_multi_turn(self) -> int:
        if self.motor_velocity != 0.0 or self.traj != self.goal:
            return p.RESULT_FAIL
        turns = math.floor(self.motor / TICKS_PER_REV)
        for attr in ("motor", "traj", "goal"):
            setattr(self, attr, getattr(self, attr) - turns * TICKS_PER_REV)
        self._sync_present()
        return 0

    def heard(self) -> None:
        """An instruction packet reached this servo (for the Bus Watchdog)."""
        self.last_packet_s = self.time_s

    # ---- profile generator -----------------------------------------------------------------------
    def _start_profile(self, goal: float) -> None:
        self.goal = float(goal)
        pv, pa = self.get("profile_velocity"), self.get("profile_acceleration")
        distance = abs(self.goal - self.traj)
        if pv == 0:
            self.move_speed, self.move_accel, self.profile_type = math.inf, math.inf, 0b00
            return
        if self.get("drive_mode") & TIME_BASED_PROFILE:
            total_s, accel_s = pv / 1000.0, min(pa, pv / 2) / 1000.0
            self.move_speed = distance / max(total_s - accel_s, 1e-6)
            self.move_accel = self.move_speed / accel_s if accel_s > 0 else math.inf
        else:
            self.move_speed = ticks_per_s(pv)
            self.move_accel = ticks_per_s2(pa) if pa > 0 else math.inf
        if self.move_speed <= 0 or self.move_accel <= 0:  # nothing to move (a time-based goal it is already at)
            self.move_speed, self.move_accel, self.profile_type = math.inf, math.inf, 0b00
        elif math.isinf(self.move_accel):
            self.profile_type = 0b01
        else:
            self.profile_type = 0b11 if distance >= self.move_speed**2 / self.move_accel else 0b10

    def _profile_step(self, dt: float) -> None:
        """One step of the trajectory toward the goal: accelerate, cruise, brake — exact for a trapezoid
        (velocity integrated by the trapezoid rule; braking solved for the distance left)."""
        remaining = self.goal - self.traj
        if math.isinf(self.move_speed):  # step: the trajectory jumps to the goal
            self.traj, self.traj_velocity = self.goal, 0.0
            return
        if abs(remaining) < 1e-9 and abs(self.traj_velocity) < 1e-9:
            self.traj, self.traj_velocity = self.goal, 0.0
            return
        direction = math.copysign(1.0, remaining)
        distance, speed = abs(remaining), direction * self.traj_velocity  # speed along the move
        if math.isinf(self.move_accel):  # rectangular: full speed at once, stop at the goal
            step = min(self.move_speed, distance / dt)
            self.traj += direction * step * dt
            self.traj_velocity = direction * step if self.traj != self.goal else 0.0
            return
        accel = self.move_accel
        # The fastest next speed from which braking at `accel` still stops exactly at the goal.
        brake = accel * (-dt / 2 + math.sqrt(max(dt * dt / 4 - 2 * (speed * dt / 2 - distance) / accel, 0.0)))
        following = max(min(self.move_speed, speed + accel * dt, brake), speed - accel * dt)
        moved = (speed + following) / 2 * dt
        if moved >= distance or (following <= 0 and distance < 0.5):
            self.traj, self.traj_velocity = self.goal, 0.0
        else:
            self.traj += direction * moved
            self.traj_velocity = direction * following

    # ---- physics --------------------------------------------------------------------------------
    def advance(self, now_s: float, sync: bool = True) -> None:
        """Run the servo in 1 ms steps up to `now_s`; then (`sync`) write its present state into the
        control table. The table is read only by instructions, so a caller stepping many milliseconds
        between two instructions syncs only before the next one (it was ~60 % of the stepping's CPU)."""
        while self.time_s + STEP_S <= now_s + 1e-12:
            self.time_s += STEP_S
            self._step(STEP_S)
        if sync:
            self._sync_present()

    def _step(self, dt: float) -> None:
        watchdog = self.get("bus_watchdog")
        silent_s = self.time_s - self.last_packet_s
        if self.torque and 0 < watchdog < WATCHDOG_TRIPPED and silent_s > watchdog * WATCHDOG_UNIT_S:
            self.goal, self.traj_velocity = self.traj, 0.0  # stop where the profile is
            self._pending_goal = None
            self.set("profile_velocity", 0)
            self.set("profile_acceleration", 0)
            self.set("bus_watchdog", WATCHDOG_TRIPPED)
        before = self.motor_velocity
        if self._pending_goal is not None and self.time_s >= self._pending_goal[0] - 1e-9:
            self._start_profile(self._pending_goal[1])
            self._pending_goal = None
        if self.physical:
            held = self.motor
            self._drive(dt)  # the twin moves the shaft, then calls moved_by_physics
            if self.blocked:
                self.motor, self.motor_velocity = held, 0.0
            return
        if self.torque:
            self._profile_step(dt)
            error = self.traj - self.motor
            limit = self.spec.no_load_ticks_per_s * self._voltage_factor()
            velocity = 0.0 if self.blocked else max(-limit, min(limit, error / MOTOR_LAG_S))
        else:
            self.traj, self.traj_velocity, self.goal = self.motor, 0.0, self.motor
            velocity = 0.0 if self.hand_position is None else (self.hand_position - self.motor) / dt
        self.motor += velocity * dt
        self.motor_velocity = velocity
        effort = min(1.0, abs(velocity - before) / dt / 2e5 + abs(velocity) / 2e4) if self.torque else 0.0
        self._heat(effort, dt)

    def _drive(self, dt: float) -> None:
        """The firmware's period with the twin: profile, then the position PID and feed-forward → `drive_pwm`."""
        if not self.torque:
            self.traj, self.traj_velocity, self.goal = self.motor, 0.0, self.motor
            self.drive_pwm = 0.0
            return
        before = self.traj_velocity
        self._profile_step(dt)
        gains = (self.get("position_p_gain"), self.get("position_i_gain"), self.get("position_d_gain"),
                 self.get("feedforward_1st_gain"), self.get("feedforward_2nd_gain"))
        self.drive_pwm = self.controller.pwm(gains, self.traj - self.motor, self.traj_velocity * dt,
                                             (self.traj_velocity - before) * dt, self.get("pwm_limit"))

    def moved_by_physics(self, ticks: float, ticks_per_s: float, torque_nm: float, dt: float) -> None:
        """The twin's result for this period: the true shaft, its speed and the motor's torque."""
        self.motor, self.motor_velocity, self.shaft_torque_nm = ticks, ticks_per_s, torque_nm
        motor = self.motor_model
        limit = self.current_limit_a()
        saturated = self.torque and (abs(self.drive_pwm) >= self.get("pwm_limit") - 0.5 or (
            limit is not None and abs(torque_nm) >= limit * motor.torque_per_amp - 1e-9))
        self._saturated_s = self._saturated_s + dt if saturated else 0.0
        if self._saturated_s >= OVERLOAD_S:
            self.raise_hardware_error(OVERLOAD)
        self._heat(min(1.0, abs(torque_nm) / motor.peak_torque_nm) if self.torque else 0.0, dt)

    def supply_volts(self) -> float:
        return (self.table.nominal_voltage_01v - self.voltage_sag_01v) / 10.0

    def current_limit_a(self) -> float | None:
        """The Current Limit in amperes (physical, of a model that measures current), else None."""
        unit = self.motor_model.drive.current_unit_a if self.motor_model is not None else None
        return None if unit is None else self.get("current_limit") * unit

    def _heat(self, effort: float, dt: float) -> None:
        """Temperature from effort (0…1), the temperature and voltage limits."""
        self.temperature += (HEAT_PER_EFFORT_C_S * effort - (self.temperature - AMBIENT_C) / COOLING_S) * dt
        if self.temperature >= self.get("temperature_limit"):
            self.raise_hardware_error(OVERHEATING)
        voltage = self.table.nominal_voltage_01v - self.voltage_sag_01v
        if not self.get("min_voltage_limit") <= voltage <= self.get("max_voltage_limit"):
            self.raise_hardware_error(VOLTAGE_ERROR)
        self._load = effort

    def _load_register(self) -> int:
        """Present Load (XL430, 0.1 % of stall torque) or Present Current (its model's unit)."""
        item = self.table.at(126)
        motor = self.motor_model
        if motor is None:
            sign = 1 if self.motor_velocity >= 0 else -1
            value = round(1000 * self._load * sign)
        else:
            if motor.drive.current_unit_a is None:
                value = round(1000 * self.shaft_torque_nm / motor.peak_torque_nm)
            else:
                value = round(self.shaft_torque_nm / motor.torque_per_amp / motor.drive.current_unit_a)
        return max(item.low, min(item.high, value)) if item is not None else value

    def _voltage_factor(self) -> float:
        return max(0.0, (self.table.nominal_voltage_01v - self.voltage_sag_01v) / self.table.nominal_voltage_01v)

    def raise_hardware_error(self, bit: int) -> None:
        """Set a Hardware Error Status bit; one in the Shutdown mask cuts the torque until a reboot."""
        self.set("hardware_error_status", self.hardware_error | bit)
        if bit & self.get("shutdown"):
            self.set("torque_enable", 0)

    def _sync_present(self) -> None:
        offset = self.get("homing_offset")
        present = round(self.motor) + offset
        self.set("present_position", present)
        self.set("present_velocity", round(self.motor_velocity * 60.0 / TICKS_PER_REV / VELOCITY_UNIT_RPM))
        self.set("position_trajectory", round(self.traj) + offset)
        self.set("velocity_trajectory", round(self.traj_velocity * 60.0 / TICKS_PER_REV / VELOCITY_UNIT_RPM))
        self.set("realtime_tick", int(self.time_s * 1000) % 32768)
        self.set("present_temperature", max(0, min(255, round(self.temperature))))
        self.set("present_input_voltage", self.table.nominal_voltage_01v - self.voltage_sag_01v)
        self._store(126, 2, self._load_register(), signed=True)
        if self.physical:
            self.set("present_pwm", round(self.drive_pwm))
        moving_threshold = ticks_per_s(self.get("moving_threshold"))
        profiling = self.torque and (self.traj != self.goal or self.traj_velocity != 0.0)
        self.set("moving", int(profiling or abs(self.motor_velocity) > moving_threshold))
        status = (int(abs(self.goal - self.motor) <= IN_POSITION_TICKS) | (0x02 if profiling else 0)
                  | (0x08 if abs(self.traj - self.motor) > FOLLOWING_ERROR_TICKS else 0) | (self.profile_type << 4))
        self.set("moving_status", status)
        self.set("registered_instruction", int(self.registered is not None))
