"""The metering task every env face shares: options, the measurement block, actions, observations, rewards, info."""
