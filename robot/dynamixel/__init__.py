"""Dynamixel X-series servos: model specifications (models.py); the bus driver arrives with `perform`."""
