"""Everything that makes scenes: the built-in procedural generator, nuPlan and Argoverse 2 readers, the shared vector map."""
