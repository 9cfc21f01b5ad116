"""Design 2, ``signaling``: GIVER and RECEIVER controllers joined by two binary signals.

Where things are:

* ``design``: ``build`` adds the two controllers and the channel to a trial's diagram.
* ``arm_controller``: ``HandoverArmController``, one arm's LeafSystem; it runs its role's table.
* ``giver`` and ``receiver``: each role's transition table, guards, activities and actions.
* ``modes``: the two roles' modes; ``channel``: the two signals each way.
* ``memory``, ``percepts``, ``arm``: what an arm remembers, senses in a step, and plans with.
* ``receiver_grasp``: how the RECEIVER chooses its hand-over grasp (Algorithm 1).
* ``workspace``: the agreed poses and the swing geometry; ``params``: the settings.
"""
