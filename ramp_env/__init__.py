"""ramp-env: a freeway ramp-metering benchmark on a Godunov LWR motorway."""

__version__ = "0.1.0"
