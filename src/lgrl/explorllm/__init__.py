"""ExploRLLM's letters-and-bowls tabletop (the seed's second paper), built in ManiSkill3 from code.

``letters`` holds the letter shapes (box strokes in a letter frame); ``tabletop`` the envs
``PlaceLetterInBowl-v1`` and ``LettersToBowls-v1`` with a floating suction tool whose pick / place
primitives are one RL step each. Importing this package is cheap; import ``lgrl.explorllm.tabletop``
to register the envs with ManiSkill.
"""
