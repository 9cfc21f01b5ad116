"""Trials and their scores: tasks, the runner, monitors, results, the comparison and its report, the pick-and-lift trial."""
