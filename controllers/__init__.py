"""Open-loop controllers: pure functions of (parameters, time) giving joint targets."""
