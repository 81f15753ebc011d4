"""ManiSkill3 tasks rebuilt from code (the LGRL paper's RLBench tasks), with their lgrl adapters."""
