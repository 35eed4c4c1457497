"""Haptic feedback: modes that turn requests and the tracked body into actuator commands, and the devices that
send them (see docs/haptics.md)."""
