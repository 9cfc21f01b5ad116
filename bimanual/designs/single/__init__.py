"""Design 3, ``single``: one controller for both arms, with joint paths from the recursive QCQP."""
