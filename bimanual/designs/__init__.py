"""The three controller designs of the paper (geofenced, signaling, single) and their registry."""
