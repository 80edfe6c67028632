"""Expert review: the queue, verdicts, and the refiner's suggestions."""
