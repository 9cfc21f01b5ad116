"""Planning for two arms at once: the geofence, the QCQP step (Eq. 2), the recursive planner, the whole-arm check."""
