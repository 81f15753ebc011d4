"""lgrl: LLM-guided RL for robot manipulation."""
