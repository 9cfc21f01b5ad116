"""The course around the package: grading, the demo, notebook scenes and drawings, the install check."""
