"""Road data: the network, its diagrams, the demand scenarios and what happens on a day (incidents, weather, the calendar, roadworks), the signals' timing, the sizing rules."""
