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

- module: sim/rules/collision_class.py
  operator: ReplaceBinaryOperator_Add_Sub
  line: "lane = jnp.floor(corner_d_m / lane_width_m + 0.5)"
  reason: "floor(x - 0.5) = floor(x + 0.5) - 1: every corner's lane index moves by the same integer, so whether they differ does not change"
- module: sim/rules/collision_class.py
  operator: NumberReplacer
  line: "lane = jnp.floor(corner_d_m / lane_width_m + 0.5)"
  occurrence: 20
  reason: "+1.5 instead of +0.5 moves every lane index by one: whether the corners' lanes differ does not change"
- module: sim/rules/collision_class.py
  operator: ReplaceComparisonOperator_Eq_GtE
  line: 'track_stopped = (agent["speed_mps"] <= STOPPED_SPEED_MPS) | (agent["agent_type"] == AgentType.STATIC_OBJECT)'
  reason: "STATIC_OBJECT (4) is the largest AgentType; scene validation refuses any other value"
- module: sim/rules/collision_class.py
  operator: ReplaceComparisonOperator_NotEq_Gt
  line: "return lane.max(-1) != lane.min(-1)"
  reason: "a maximum is never below the minimum: != and > agree"
- module: sim/rules/collision_class.py
  operator: ReplaceComparisonOperator_Lt_NotEq
  line: "key = jnp.where(labelled_key < num_steps * k, labelled_key, any_key)"
  reason: "keys are minima over values that are at most num_steps * k: < and != agree"
- module: sim/rules/collision_class.py
  operator: ReplaceComparisonOperator_Lt_NotEq
  line: "found = key < num_steps * k"
  reason: "keys are minima over values that are at most num_steps * k: < and != agree"
- module: sim/rules/collision_class.py
  operator: ReplaceUnaryOperator_Delete_USub
  line: "labelled_key = jnp.where(is_labelled, step * k + slots, num_steps * k).min(-1)"
  reason: "the slot arrays are (N, k) by the function's contract (check_collisions' slots): axis 1 is the last axis"
- module: sim/rules/collision_class.py
  operator: ReplaceUnaryOperator_Delete_USub
  line: "any_key = jnp.where(hit, step * k + slots, num_steps * k).min(-1)"
  reason: "the slot arrays are (N, k) by the function's contract (check_collisions' slots): axis 1 is the last axis"
- module: sim/rules/collision_class.py
  operator: ReplaceUnaryOperator_Delete_USub
  line: 'return {"collision": is_labelled.any(-1), "any_contact": hit.any(-1),'
  reason: "the slot arrays are (N, k) by the function's contract (check_collisions' slots): axis 1 is the last axis"
- module: sim/rules/collision_class.py
  operator: NumberReplacer
  line: "safe_step = jnp.maximum(step, 0)"
  reason: "only slots without a contact have step -1; whatever is read for them is masked out by hit before use"
- module: sim/rules/collision_class.py
  operator: NumberReplacer
  line: "pick = lambda values: jnp.take_along_axis(values, slot[:, None], -1)[:, 0]  # noqa: E731"
  reason: "the gathered axis has length 1: index -1 is index 0, and JAX clamps the out-of-range index 1 to 0"

- module: eval/label_parser.py
  operator: ReplaceOrWithAnd
  line: "if not text or not text.strip():"
  reason: "whitespace-only text then reaches the search, where no pattern matches whitespace: None either way"
