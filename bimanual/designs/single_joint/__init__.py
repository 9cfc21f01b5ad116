"""Design ``single_joint``: the single controller with both arms' swaps planned and commanded in joint space.

The state machines, picking, placing and scheduling are the ``single`` design's (schedule
``together``: both arms carry at once and return at once, no turns). Each joint move is planned
for both arms' 14 joints together with ``bimanual.planning.joint_space`` (whole arms, grippers
and held objects kept ``margin_m`` apart) and executed as a joint trajectory: ``command`` passes
the planned joints straight to the arms' drivers while a swap runs, differential IK's otherwise.
``plans`` turns a planned path into each arm's plan, ``scheduler`` plans the moves, ``executed``
checks every executed swap against its plan, ``pick_check`` holds each pick (differential IK)
against the other arm: it waits while that arm moves, or is planned in joint space when it
stands; ``controller`` holds the LeafSystem and ``build``.
"""
