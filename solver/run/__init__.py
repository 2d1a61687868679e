"""Running a scenario: the stepper, the recording simulation, batches, and the result."""
