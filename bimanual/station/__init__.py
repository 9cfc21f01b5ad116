"""The station: scenario files, bundled models, the Drake Diagram of two arms, spawning, Meshcat."""
