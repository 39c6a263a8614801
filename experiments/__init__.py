"""Experiments that compose the stages (above vlm and eval, which they both use): the learnability bench, the
input ablation, and the experiments to come. Nothing below imports them."""
