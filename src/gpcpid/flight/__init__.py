"""Flights: the flight condition along a trajectory, the loop flown along it with a
time-varying plant and scheduled gains, and its along-flight analysis (issue 20)."""
