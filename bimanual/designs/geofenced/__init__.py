"""Design 1, ``geofenced``: separate controllers that share nothing but workspace assumptions."""
