"""X-series control tables (XL430-W250, XM430-W350, XL330-M288): address, size, access, default, range.

From the ROBOTIS e-manual pages of each model. EEPROM items (address < 64) are writable only with
torque off. Ranges that depend on other items (Goal Position within the position limits, Goal
Velocity within the Velocity Limit) are checked by the servo, not here. Indirect addresses are plain
storage here (no indirection modelled).
"""

from __future__ import annotations

from dataclasses import dataclass

EEPROM_END = 64


@dataclass(frozen=True)
class Item:
    address: int
    size: int
    name: str
    writable: bool
    default: int
    low: int
    high: int
    signed: bool = False

    @property
    def eeprom(self) -> bool:
        return self.address < EEPROM_END


def _common() -> list[Item]:
    r, rw = False, True
    return [
        Item(0, 2, "model_number", r, 0, 0, 65535),
        Item(2, 4, "model_information", r, 0, 0, 2**32 - 1),
        Item(6, 1, "firmware_version", r, 46, 0, 255),
        Item(7, 1, "id", rw, 1, 0, 252),
        Item(8, 1, "baud_rate", rw, 1, 0, 7),
        Item(9, 1, "return_delay_time", rw, 250, 0, 254),
        Item(10, 1, "drive_mode", rw, 0, 0, 13),
        Item(11, 1, "operating_mode", rw, 3, 0, 16),
        Item(12, 1, "secondary_id", rw, 255, 0, 255),
        Item(13, 1, "protocol_type", rw, 2, 1, 2),
        Item(20, 4, "homing_offset", rw, 0, -1_044_479, 1_044_479, signed=True),
        Item(24, 4, "moving_threshold", rw, 10, 0, 1023),
        Item(31, 1, "temperature_limit", rw, 72, 0, 100),
        Item(32, 2, "max_voltage_limit", rw, 140, 60, 140),
        Item(34, 2, "min_voltage_limit", rw, 60, 60, 140),
        Item(36, 2, "pwm_limit", rw, 885, 0, 885),
        Item(44, 4, "velocity_limit", rw, 265, 0, 1023),
        Item(48, 4, "max_position_limit", rw, 4095, 0, 4095),
        Item(52, 4, "min_position_limit", rw, 0, 0, 4095),
        Item(60, 1, "startup_configuration", rw, 0, 0, 3),
        Item(63, 1, "shutdown", rw, 52, 0, 255),
        Item(64, 1, "torque_enable", rw, 0, 0, 1),
        Item(65, 1, "led", rw, 0, 0, 1),
        Item(68, 1, "status_return_level", rw, 2, 0, 2),
        Item(69, 1, "registered_instruction", r, 0, 0, 1),
        Item(70, 1, "hardware_error_status", r, 0, 0, 255),
        Item(76, 2, "velocity_i_gain", rw, 1000, 0, 16383),
        Item(78, 2, "velocity_p_gain", rw, 100, 0, 16383),
        Item(80, 2, "position_d_gain", rw, 4000, 0, 16383),
        Item(82, 2, "position_i_gain", rw, 0, 0, 16383),
        Item(84, 2, "position_p_gain", rw, 640, 0, 16383),
        Item(88, 2, "feedforward_2nd_gain", rw, 0, 0, 16383),
        Item(90, 2, "feedforward_1st_gain", rw, 0, 0, 16383),
        Item(98, 1, "bus_watchdog", rw, 0, 0, 127),
        Item(100, 2, "goal_pwm", rw, 0, -885, 885, signed=True),
        Item(104, 4, "goal_velocity", rw, 0, -1023, 1023, signed=True),
        Item(108, 4, "profile_acceleration", rw, 0, 0, 32767),
        Item(112, 4, "profile_velocity", rw, 0, 0, 32767),
        Item(116, 4, "goal_position", rw, 0, -1_048_575, 1_048_575, signed=True),
        Item(120, 2, "realtime_tick", r, 0, 0, 32767),
        Item(122, 1, "moving", r, 0, 0, 1),
        Item(123, 1, "moving_status", r, 0, 0, 255),
        Item(124, 2, "present_pwm", r, 0, -885, 885, signed=True),
        Item(126, 2, "present_load", r, 0, -1000, 1000, signed=True),
        Item(128, 4, "present_velocity", r, 0, -(2**31), 2**31 - 1, signed=True),
        Item(132, 4, "present_position", r, 0, -(2**31), 2**31 - 1, signed=True),
        Item(136, 4, "velocity_trajectory", r, 0, -(2**31), 2**31 - 1, signed=True),
        Item(140, 4, "position_trajectory", r, 0, -(2**31), 2**31 - 1, signed=True),
        Item(144, 2, "present_input_voltage", r, 0, 0, 65535),
        Item(146, 1, "present_temperature", r, 25, 0, 255),
        Item(147, 1, "backup_ready", r, 0, 0, 1),
    ] + [Item(168 + 2 * i, 2, f"indirect_address_{i + 1}", rw, 224 + i, 64, 661) for i in range(28)] + [
        Item(224 + i, 1, f"indirect_data_{i + 1}", rw, 0, 0, 255) for i in range(28)
    ]


@dataclass(frozen=True)
class ModelTable:
    """One model's control table, its nominal supply voltage and its valid operating modes."""

    name: str
    items: tuple[Item, ...]
    nominal_voltage_01v: int
    operating_modes: tuple[int, ...]

    def __post_init__(self) -> None:
        object.__setattr__(self, "_by_name", {i.name: i for i in self.items})
        object.__setattr__(self, "_by_address", {i.address: i for i in self.items})

    def item(self, name: str) -> Item:
        return self._by_name[name]  # type: ignore[attr-defined]

    def at(self, address: int) -> Item | None:
        return self._by_address.get(address)  # type: ignore[attr-defined]

    @property
    def size(self) -> int:
        return max(i.address + i.size for i in self.items)


def _model(name: str, overrides: dict[str, dict], voltage: int, modes: tuple[int, ...],
           extra: tuple[Item, ...] = ()) -> ModelTable:
    items = []
    for item in _common() + list(extra):
        change = overrides.get(item.name, {})
        items.append(Item(**{**item.__dict__, **change}))
    return ModelTable(name, tuple(sorted(items, key=lambda i: i.address)), voltage, modes)


TABLES: dict[str, ModelTable] = {
    "XL430-W250": _model("XL430-W250", {"model_number": {"default": 1060}}, 111, (1, 3, 4, 16)),
    "XM430-W350": _model(
        "XM430-W350",
        {"model_number": {"default": 1020}, "velocity_limit": {"default": 200}, "temperature_limit": {"default": 80},
         "max_voltage_limit": {"default": 160, "high": 160, "low": 95},
         "min_voltage_limit": {"default": 95, "low": 95, "high": 160},
         "present_load": {"name": "present_current", "low": -1193, "high": 1193},
         "position_p_gain": {"default": 800}, "position_d_gain": {"default": 0}},
        120, (0, 1, 3, 4, 5, 16),
        extra=(Item(38, 2, "current_limit", True, 1193, 0, 1193),),
    ),
    "XL330-M288": _model(
        "XL330-M288",
        {"model_number": {"default": 1200}, "velocity_limit": {"default": 445, "high": 2047},
         "temperature_limit": {"default": 70},
         "max_voltage_limit": {"default": 70, "low": 31, "high": 70},
         "min_voltage_limit": {"default": 35, "low": 31, "high": 70},
         "present_load": {"name": "present_current", "low": -1750, "high": 1750},
         "position_p_gain": {"default": 400}, "position_d_gain": {"default": 0},
         "velocity_p_gain": {"default": 180}, "velocity_i_gain": {"default": 1600}},
        50, (0, 1, 3, 4, 5, 16),
        extra=(Item(38, 2, "current_limit", True, 1750, 0, 1750),),
    ),
}


# ---- the vocabulary the driver, the bring-up tools and the simulator share -------------------------------
_COMMON = {item.name: item for item in _common()}


def _address(name: str) -> int:
    return _COMMON[name].address


# Addresses (the same in the three models; each stated once, in the table above)
ID, BAUD_RATE, RETURN_DELAY, DRIVE_MODE, OPERATING_MODE = (
    _address(n) for n in ("id", "baud_rate", "return_delay_time", "drive_mode", "operating_mode"))
TEMPERATURE_LIMIT, MAX_VOLTAGE, MIN_VOLTAGE = (
    _address(n) for n in ("temperature_limit", "max_voltage_limit", "min_voltage_limit"))
VELOCITY_LIMIT, MAX_POSITION, MIN_POSITION = (
    _address(n) for n in ("velocity_limit", "max_position_limit", "min_position_limit"))
TORQUE_ENABLE, HARDWARE_ERROR, BUS_WATCHDOG = (
    _address(n) for n in ("torque_enable", "hardware_error_status", "bus_watchdog"))
PROFILE_ACCELERATION, PROFILE_VELOCITY, GOAL_POSITION = (
    _address(n) for n in ("profile_acceleration", "profile_velocity", "goal_position"))
PRESENT_POSITION, PRESENT_VOLTAGE, PRESENT_TEMPERATURE = (
    _address(n) for n in ("present_position", "present_input_voltage", "present_temperature"))

# Baud Rate (8): the value stored → bits per second
BAUD_BY_INDEX = {0: 9600, 1: 57600, 2: 115200, 3: 1_000_000, 4: 2_000_000, 5: 3_000_000, 6: 4_000_000, 7: 4_500_000}
INDEX_BY_BAUD = {baud: index for index, baud in BAUD_BY_INDEX.items()}
PORT_BAUDS = tuple(b for b in BAUD_BY_INDEX.values() if b <= 4_000_000)  # what a port can be set to (termios)
FACTORY_BAUD = 57600  # and ID 1: a new X-series servo

# Units
VELOCITY_UNIT_RPM = 0.229  # Velocity Limit, Profile Velocity, Present Velocity (velocity-based profile)
ACCELERATION_UNIT_RPM2 = 214.577  # Profile Acceleration, rev/min²
WATCHDOG_UNIT_S = 0.020  # Bus Watchdog
RETURN_DELAY_UNIT_S = 2e-6  # Return Delay Time
WATCHDOG_TRIPPED = 0xFF  # Bus Watchdog reads this after it stopped the servo
WATCHDOG_MAX = _COMMON["bus_watchdog"].high  # 127 units: 2.54 s

# Operating Mode (11) and Drive Mode (10) values
POSITION_MODE, EXTENDED_POSITION_MODE = 3, 4
TIME_BASED_PROFILE = 0x04  # Drive Mode bit 2: Profile Velocity/Acceleration are times in ms

# Hardware Error Status (70) bits
VOLTAGE_ERROR, OVERHEATING, ENCODER_ERROR, ELECTRICAL_SHOCK, OVERLOAD = 0x01, 0x04, 0x08, 0x10, 0x20
HARDWARE_ERRORS = {VOLTAGE_ERROR: "input voltage error", OVERHEATING: "overheating",
                   ENCODER_ERROR: "motor encoder error", ELECTRICAL_SHOCK: "electrical shock", OVERLOAD: "overload"}


def describe_hardware_error(bits: int) -> str:
    """Hardware Error Status bits in words ("overheating, overload"), or the value in hex."""
    return ", ".join(name for bit, name in HARDWARE_ERRORS.items() if bits & bit) or f"0x{bits:02X}"


def to_signed(value: int, size: int) -> int:
    """A `size`-byte control-table value read as unsigned, as the signed number it stores."""
    bits = 8 * size
    return value - (1 << bits) if value >= 1 << (bits - 1) else value
