"""Training and evaluation of LGRL agents: configs, run directories, the loop, evaluation."""
