"""Design 2, ``signaling``: GIVER and RECEIVER controllers joined by two binary signals."""
