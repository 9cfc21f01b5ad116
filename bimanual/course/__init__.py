"""The course around the package: grading, the demo, notebook scenes, the install check."""
