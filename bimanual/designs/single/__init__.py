"""Design 3, ``single``: one controller for both arms, with joint paths from the recursive QCQP.

``controller`` (the LeafSystem and ``build``) runs ``arm_table`` (each arm's own transitions,
``modes`` and ``percepts``), ``safety`` (the safety stop) and ``scheduler`` (the joint moves,
planned by ``joint_plans``); ``picking``, ``placing`` and ``ownership`` do the work in a bin;
``layout`` derives the fence and poses from the scenario; ``params`` holds the settings and
``stats`` what a trial reports. ``clearance_points`` and ``together`` are its variants.
"""
