# Surviving mutants that cannot change any result, each with the reason (scripts/mutation/run.py matches
# them by module, operator and the line's text). Anything not listed here, or caught by the two general
# rules in run.py (annotations; the keyword-only marker), is a test to write.

- module: sim/rules/longitudinal.py
  operator: ReplaceComparisonOperator_Lt_LtE
  line: "while shift < mask.shape[-1]:"
  reason: "one more doubling with shift == n shifts everything out: the padding (-1) never raises the running maximum"
- module: sim/rules/longitudinal.py
  operator: ReplaceComparisonOperator_GtE_Eq
  line: "reached = run >= min_samples"
  reason: "runs grow by one per step, so the first position where a run is >= m is the one where it is == m; any run reaching m passes through m"
- module: sim/rules/longitudinal.py
  operator: NumberReplacer
  line: "shifted = jnp.pad(last_false[..., :-shift], [(0, 0)] * (mask.ndim - 1) + [(shift, 0)], constant_values=-1)"
  occurrence: 16
  reason: "padding with -2 instead of -1: every index it is compared with is >= -1, so the maximum never takes it"
