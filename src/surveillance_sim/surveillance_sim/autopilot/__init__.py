"""A stand-in MAVLink autopilot for the bridge's tests."""
