"""One grasp trial: capture, targets (pixel to pose), execution and verdict (grasp), the run, its profile."""
