"""Reference ramp-metering controllers."""
