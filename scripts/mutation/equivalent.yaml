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
  mutated: "shifted = jnp.pad(last_false[..., :-shift], [(0, 0)] * (mask.ndim - 1) + [(shift, 0)], constant_values=- 2)"
  reason: "padding with -2 instead of -1: every index it is compared with is >= -1, so the maximum never takes it"

- module: sim/rules/collision_class.py
  operator: ReplaceBinaryOperator_Add_Sub
  line: "lane = jnp.floor(corner_d_m / lane_width_m + 0.5)"
  reason: "floor(x - 0.5) = floor(x + 0.5) - 1: every corner's lane index moves by the same integer, so whether they differ does not change"
- module: sim/rules/collision_class.py
  operator: NumberReplacer
  line: "lane = jnp.floor(corner_d_m / lane_width_m + 0.5)"
  mutated: "lane = jnp.floor(corner_d_m / lane_width_m + 1.5)"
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
  line: 'return CollisionVerdict(collision=is_labelled.any(-1), any_contact=hit.any(-1),'
  reason: "the slot arrays are (N, k) by the function's contract (check_collisions' slots): axis 1 is the last axis"
- module: sim/rules/collision_class.py
  operator: NumberReplacer
  line: "safe_step = jnp.maximum(step, 0)"
  mutated: "safe_step = jnp.maximum(step, -1)"
  reason: "only slots without a contact have step -1; whatever is read for them is masked out by hit before use"
- module: sim/rules/collision_class.py
  operator: NumberReplacer
  line: "pick = lambda values: jnp.take_along_axis(values, slot[:, None], -1)[:, 0]  # noqa: E731"
  mutated: ["pick = lambda values: jnp.take_along_axis(values, slot[:, None], -1)[:, 1]  # noqa: E731", "pick = lambda values: jnp.take_along_axis(values, slot[:, None], -1)[:, -1]  # noqa: E731"]
  reason: "the gathered axis has length 1: index -1 is index 0, and JAX clamps the out-of-range index 1 to 0"

- module: drivemrp/label_parser.py
  operator: ReplaceOrWithAnd
  line: "if not text or not text.strip():"
  reason: "whitespace-only text then reaches the search, where no pattern matches whitespace: None either way"
- module: sim/rules/collision_class.py
  operator: NumberReplacer
  line: "lane = jnp.floor(corner_d_m / lane_width_m + 0.5)"
  mutated: "lane = jnp.floor(corner_d_m / lane_width_m + -0.5)"
  reason: "-0.5 instead of +0.5 moves every lane index by one: whether the corners' lanes differ does not change"
- module: sim/rules/collision_class.py
  operator: ReplaceComparisonOperator_NotEq_Gt
  line: "LABEL_CLASS_CHOICES = tuple(name for c, name in COLLISION_CLASS_NAMES.items() if c != CollisionClass.NONE)"
  reason: "NONE (0) is the smallest class: != NONE and > NONE pick the same classes"
- module: sim/rules/collision_class.py
  operator: ReplaceComparisonOperator_Lt_LtE
  line: "front_contact = front_overlap | (front_distance < margin_m)"
  reason: "differs only where a float32 distance equals the margin to the last bit; the contact margin's own on-the-bound case is tested in the collision rule"
- module: sim/rules/collision_class.py
  operator: ReplaceComparisonOperator_Gt_GtE
  line: "behind = jnp.abs(jnp.arctan2(across, along)) > BEHIND_ANGLE_RAD"
  reason: "differs only where a float32 angle equals 150 degrees to the last bit (149 / 150.5 / 151 are tested)"
- module: sim/rules/collision_class.py
  operator: ReplaceBinaryOperator_Add_Sub
  line: "corner_d = (d_m[..., None, None] + along * sin_r + across * cos_r"
  reason: "across is (+w/2, -w/2): the sign swaps the left and right corners, the same four offsets"
- module: sim/rules/collision_class.py
  operator: NumberReplacer
  line: '"half_length": box[..., 3] / 2, "half_width": box[..., 4] / 2,'
  mutated: "\"half_length\": box[..., 3] / 2, \"half_width\": box[..., 5] / 2,"
  reason: "box has 5 fields: index 5 is out of range, and JAX's gather clamps it to 4, the same field"

- module: sim/rules/collision.py
  operator: ReplaceComparisonOperator_Lt_NotEq
  line: "any_hit = first_step < num_steps"
  reason: "first_step is a minimum over values that are at most num_steps: < and != agree"
- module: sim/rules/collision.py
  operator: ReplaceComparisonOperator_Lt_NotEq
  line: "has_agent = min_distance < _FAR_M"
  reason: "distances are below _FAR_M (1000 km) or exactly _FAR_M where no agent is valid: < and != agree"
- module: sim/rules/collision.py
  operator: ReplaceComparisonOperator_Lt_LtE
  line: 'saturated = ((agent_bound < margin_m).sum(-1) >= k) & ~contacts.collision'
  reason: "differs only where a float32 bound equals the margin to the last bit"
- module: sim/rules/collision.py
  operator: ReplaceUnaryOperator_Delete_USub
  line: "agent_move = jnp.where(agent_valid[:, 1:] & agent_valid[:, :-1], agent_step, 0.0).max(-1, initial=0.0)  # (A,)"
  reason: "agent fields are (A, F) by the function's contract: axis 1 is the last axis"
- module: sim/rules/collision.py
  operator: ReplaceUnaryOperator_Delete_USub
  line: "ego_move = jnp.sqrt(jnp.diff(ego_x, axis=1) ** 2 + jnp.diff(ego_y, axis=1) ** 2).max(-1, initial=0.0)  # (N, ,)"
  reason: "ego fields are (N, F) by the function's contract: axis 1 is the last axis"
- module: sim/rules/collision.py
  operator: ReplaceUnaryOperator_Delete_USub
  line: "best = jnp.argmin(per_agent_min, axis=-1)"
  reason: "per_agent_min is (N, k): axis 1 is the last axis"
- module: sim/rules/collision.py
  operator: ReplaceUnaryOperator_Delete_USub
  line: "min_distance = per_agent_min.min(-1)"
  reason: "per_agent_min is (N, k): axis 1 is the last axis"
- module: sim/rules/collision.py
  operator: ReplaceUnaryOperator_Delete_USub
  line: 'closest_agent=jnp.where(has_agent, jnp.take_along_axis(nearest, best[:, None], -1)[:, 0], -1),'
  reason: "nearest is (N, k): axis 1 is the last axis"
- module: sim/rules/collision.py
  operator: NumberReplacer
  line: "closest_row = jnp.take_along_axis(exact, best[:, None, None], axis=1)[:, 0]             # (N, F)"
  mutated: ["closest_row = jnp.take_along_axis(exact, best[:, None, None], axis=1)[:, 1]             # (N, F)", "closest_row = jnp.take_along_axis(exact, best[:, None, None], axis=1)[:, -1]             # (N, F)"]
  reason: "the gathered axis has length 1: index -1 is index 0, and JAX clamps the out-of-range index 1 to 0"
- module: sim/rules/collision.py
  operator: NumberReplacer
  line: 'closest_agent=jnp.where(has_agent, jnp.take_along_axis(nearest, best[:, None], -1)[:, 0], -1),'
  mutated: ["\"closest_agent\": jnp.where(has_agent, jnp.take_along_axis(nearest, best[:, None], -1)[:, 1], -1),", "\"closest_agent\": jnp.where(has_agent, jnp.take_along_axis(nearest, best[:, None], -1)[:, -1], -1),"]
  reason: "the gathered axis has length 1: index -1 is index 0, and JAX clamps the out-of-range index 1 to 0"
- module: sim/rules/collision.py
  operator: NumberReplacer
  line: "def check_collisions(ego_box, agent_box, agent_valid, *, margin_m: float, top_k: int, window: int = 8,"
  mutated: ["def check_collisions(ego_box, agent_box, agent_valid, *, margin_m: float, top_k: int, window: int = 9,", "def check_collisions(ego_box, agent_box, agent_valid, *, margin_m: float, top_k: int, window: int = 7,"]
  reason: "the window only sets where the pre-filter's lower bound is taken; the bound holds for any window (tested against shapely), callers pass their own"
- module: sim/rules/collision.py
  operator: NumberReplacer
  line: "agent_move = jnp.where(agent_valid[:, 1:] & agent_valid[:, :-1], agent_step, 0.0).max(-1, initial=0.0)  # (A,)"
  mutated: "agent_move = jnp.where(agent_valid[:, 1:] & agent_valid[:, :-1], agent_step, -1.0).max(-1, initial=0.0)  # (A,)"
  reason: "-1 instead of 0 for steps without both ends valid: the maximum starts at 0 (initial), so neither is ever taken"
- module: sim/rules/collision.py
  operator: NumberReplacer
  line: "radius_ego = 0.5 * jnp.hypot(ego_box[:, centres, 3], ego_box[:, centres, 4])              # (N, Nw)"
  mutated: "radius_ego = 0.5 * jnp.hypot(ego_box[:, centres, 3], ego_box[:, centres, 5])              # (N, Nw)"
  reason: "box has 5 fields: index 5 is out of range, and JAX's gather clamps it to 4, the same field"

- module: sim/rules/drivable_area.py
  operator: ReplaceBinaryOperator_Sub_Add
  line: "u0 = jnp.clip(jnp.floor(u), 0, width - 2).astype(jnp.int32)"
  reason: "only u = width - 1 exactly (the last centre) reaches the clip: it reads cell width-1 with weight 1 either way (the cell beyond gets weight 0); larger u is outside the window and masked"
- module: sim/rules/drivable_area.py
  operator: ReplaceBinaryOperator_Sub_Add
  line: "v0 = jnp.clip(jnp.floor(v), 0, height - 2).astype(jnp.int32)"
  reason: "only v = height - 1 exactly reaches the clip: the last row is read with weight 1 either way; larger v is masked"
- module: sim/rules/drivable_area.py
  operator: NumberReplacer
  line: "u0 = jnp.clip(jnp.floor(u), 0, width - 2).astype(jnp.int32)"
  mutated: "u0 = jnp.clip(jnp.floor(u), -1, width - 2).astype(jnp.int32)"
  reason: "points inside the window have u >= 0, so floor(u) never goes below 0; the others are masked"
- module: sim/rules/drivable_area.py
  operator: NumberReplacer
  line: "fu = jnp.clip(u - u0, 0.0, 1.0)"
  mutated: "fu = jnp.clip(u - u0, -1.0, 1.0)"
  reason: "u0 <= floor(u) for every point inside the window, so u - u0 is never negative; the others are masked"
- module: sim/rules/drivable_area.py
  operator: NumberReplacer
  line: "v = (points_xy[..., 1] - origin_xy[1]) / resolution_m - 0.5"
  mutated: "v = (points_xy[..., 2] - origin_xy[1]) / resolution_m - 0.5"
  reason: "the last axis has 2 entries: JAX clamps index 2 to 1, the same y"
- module: sim/rules/drivable_area.py
  operator: ReplaceComparisonOperator_Gt_GtE
  line: "over = distance > tolerance_m"
  reason: "differs only where an interpolated float32 distance equals the tolerance to the last bit (the tolerance's effect is tested at 0.1-0.2 m)"
- module: sim/rules/drivable_area.py
  operator: ReplaceUnaryOperator_Delete_USub
  line: "departed = over.any(-1)"
  reason: "distances are (N, F) by the function's contract (corners (N, F, 4, 2)): axis 1 is the last axis"
- module: sim/rules/drivable_area.py
  operator: ReplaceUnaryOperator_Delete_USub
  line: 'return DrivableResult(departed=departed, max_departure_m=distance.max(-1),'
  reason: "distances are (N, F) by the function's contract: axis 1 is the last axis"
- module: sim/rules/drivable_area.py
  operator: ReplaceUnaryOperator_Delete_USub
  line: 'first_departure_step=jnp.where(departed, jnp.argmax(over, -1), -1),'
  reason: "distances are (N, F) by the function's contract: axis 1 is the last axis"
- module: sim/rules/collision.py
  operator: ReplaceComparisonOperator_Lt_NotEq
  line: 'slot_first_step=jnp.where(first_per_agent < num_steps, first_per_agent, -1))'
  reason: "first_per_agent is a minimum over values that are at most num_steps: < and != agree"
- module: sim/rules/collision.py
  operator: ReplaceComparisonOperator_LtE_Eq
  line: "closest_step = jnp.where(closest_row <= min_distance[:, None], steps, num_steps).min(-1)"
  reason: "min_distance is this row's own minimum: no entry is below it, so <= and == pick the same steps"
- module: sim/rules/collision.py
  operator: NumberReplacer
  line: "gap = jnp.take_along_axis(gap_cost, anchor[..., None], -1)[..., 0]                      # (A, Nw)"
  mutated: ["gap = jnp.take_along_axis(gap_cost, anchor[..., None], -1)[..., 1]                      # (A, Nw)", "gap = jnp.take_along_axis(gap_cost, anchor[..., None], -1)[..., -1]                      # (A, Nw)"]
  reason: "the gathered axis has length 1: index -1 is index 0, and JAX clamps the out-of-range index 1 to 0"
- module: sim/rules/collision.py
  operator: NumberReplacer
  line: "collision_agent=jnp.where(any_hit, jnp.take_along_axis(nearest, collision_slot[:, None], -1)[:, 0], -1),"
  mutated: ["collision_agent=jnp.where(any_hit, jnp.take_along_axis(nearest, collision_slot[:, None], -1)[:, 1], -1),", "collision_agent=jnp.where(any_hit, jnp.take_along_axis(nearest, collision_slot[:, None], -1)[:, -1], -1),"]
  reason: "the gathered axis has length 1: index -1 is index 0, and JAX clamps the out-of-range index 1 to 0"
- module: sim/rules/collision.py
  operator: NumberReplacer
  line: "agent_box[..., 3] / 2, agent_box[..., 4] / 2))       # (N, k, F)"
  mutated: "agent_box[..., 3] / 2, agent_box[..., 5] / 2))       # (N, k, F)"
  reason: "box has 5 fields: index 5 is out of range, and JAX's gather clamps it to 4, the same field"
- module: sim/rules/collision_class.py
  operator: ReplaceUnaryOperator_Delete_USub
  line: "pick = lambda values: jnp.take_along_axis(values, slot[:, None], -1)[:, 0]  # noqa: E731"
  reason: "the slot arrays are (N, k) by the function's contract: axis 1 is the last axis"

- module: render/camera_projection.py
  operator: ReplaceComparisonOperator_Eq_LtE
  line: "if len(points) == 0:"
  reason: "a length is never negative: == 0 and <= 0 agree"
- module: render/camera_projection.py
  operator: ReplaceComparisonOperator_GtE_Gt
  line: "inside = side >= 0"
  reason: "differs only for a vertex exactly on a plane, which Sutherland-Hodgman keeps either as itself or as the intersection at t = 1, the same point"
- module: render/camera_projection.py
  operator: NumberReplacer
  line: "if len(clipped) >= 2:"
  mutated: "if len(clipped) >= 1:"
  reason: "a clip returns no vertex or at least three (inside vertices plus two per crossing pair): never exactly one"
- module: sim/rules/drivable_area.py
  operator: NumberReplacer
  line: "u0 = jnp.clip(jnp.floor(u), 0, width - 2).astype(jnp.int32)"
  mutated: "u0 = jnp.clip(jnp.floor(u), 0, width - 1).astype(jnp.int32)"
  reason: "only u = width - 1 exactly reaches the clip: it reads the last cell with weight 1 either way (the one beyond gets weight 0)"
- module: sim/rules/drivable_area.py
  operator: NumberReplacer
  line: "v0 = jnp.clip(jnp.floor(v), 0, height - 2).astype(jnp.int32)"
  mutated: ["v0 = jnp.clip(jnp.floor(v), 0, height - 1).astype(jnp.int32)", "v0 = jnp.clip(jnp.floor(v), -1, height - 2).astype(jnp.int32)"]
  reason: "v inside the window is in [0, height - 1]: floor(v) is never below 0, and only v = height - 1 exactly reaches the upper clip, read with weight 1 either way"
- module: sim/rules/drivable_area.py
  operator: NumberReplacer
  line: "fu = jnp.clip(u - u0, 0.0, 1.0)"
  mutated: "fu = jnp.clip(u - u0, 0.0, 2.0)"
  reason: "u - u0 is at most 1 for every point inside the window (u0 = floor(u), or width - 2 at u = width - 1)"
- module: sim/rules/drivable_area.py
  operator: NumberReplacer
  line: "fv = jnp.clip(v - v0, 0.0, 1.0)"
  mutated: ["fv = jnp.clip(v - v0, -1.0, 1.0)", "fv = jnp.clip(v - v0, 0.0, 2.0)"]
  reason: "v - v0 is in [0, 1] for every point inside the window"
- module: render/camera_projection.py
  operator: NumberReplacer
  line: "cam = self.to_camera(points_ego).reshape(-1, 3)"
  mutated: "cam = self.to_camera(points_ego).reshape(- 2, 3)"
  reason: "NumPy's reshape takes any negative size as the one to infer: -2 is -1"
- module: render/camera_projection.py
  operator: NumberReplacer
  line: "points = np.asarray(out).reshape(-1, 3)"
  mutated: "points = np.asarray(out).reshape(- 2, 3)"
  reason: "NumPy's reshape takes any negative size as the one to infer: -2 is -1"
- module: render/camera_projection.py
  operator: NumberReplacer
  line: "if len(points) == 0:"
  mutated: ["if len(points) == 1:", "if len(points) == -1:"]
  reason: "the break is a shortcut: an empty polygon passes every remaining plane unchanged (inside.all() of nothing is true), and a clip never leaves exactly one vertex"
- module: sim/rules/collision.py
  operator: ReplaceUnaryOperator_Delete_USub
  line: "first_key = (first_per_agent * k + slots).min(-1)                                       # (N, ,)"
  reason: "first_per_agent is (N, k): axis 1 is the last axis"
- module: sim/rules/collision.py
  operator: NumberReplacer
  line: "_FAR_M = 1e6"
  reason: "a sentinel distance (no agent), compared only with itself: any value far beyond every real distance serves"
- module: sim/rules/collision.py
  operator: NumberReplacer
  line: "centres = np.arange(min(window // 2, num_steps - 1), num_steps, window)"
  mutated: "centres = np.arange(min(window // 2, num_steps - 2), num_steps, window)"
  reason: "only horizons under 5 steps reach it: the single centre moves one step earlier (or to -1, the same last step), and half a window around it still covers every step, so the bound stays a bound"
- module: sim/rules/lane_crossing.py
  operator: NumberReplacer
  line: "_EMPTY_SLOT_M = 1e6  # empty bin slots hold a degenerate segment this far away: it can never be crossed"
  reason: "a sentinel position: any degenerate segment this far away is never crossed"
- module: sim/rules/lane_crossing.py
  operator: NumberReplacer
  line: "safe = np.maximum(seg_bins, 0)"
  mutated: "safe = np.maximum(seg_bins, -1)"
  reason: "the empty slots it indexes (-1) are overwritten with the sentinel segment and type -1 right after"
- module: sim/rules/lane_crossing.py
  operator: NumberReplacer
  line: "bin_index = jnp.clip(jnp.floor(ego_s[:, :-1] / bin_m), 0, num_bins - 1).astype(jnp.int32)   # (N, F)"
  mutated: "bin_index = jnp.clip(jnp.floor(ego_s[:, :-1] / bin_m), 0, num_bins - 0).astype(jnp.int32)   # (N, F)"
  reason: "one past the last bin, read through the gather's promise_in_bounds, which XLA on CPU clamps to the last bin: the same segments"
- module: render/camera_projection.py
  operator: ReplaceBinaryOperator_BitAnd_BitOr
  line: "for i in np.flatnonzero(~all_in & ~all_out):"
  reason: "the extra polygons it visits are wholly outside one plane, which clips them to nothing: skipped either way (and whole ones are already in the result)"
- module: render/camera_projection.py
  operator: ReplaceComparisonOperator_Eq_Lt
  line: "if len(points) == 0:"
  reason: "the break is a shortcut: an empty polygon passes every remaining plane unchanged"
- module: render/camera_projection.py
  operator: ReplaceBreakWithContinue
  line: "break"
  reason: "the break is a shortcut: an empty polygon passes every remaining plane unchanged"
- module: render/camera_projection.py
  operator: ReplaceComparisonOperator_Gt_GtE
  line: "front = cam[:, 2] > near_m"
  reason: "differs only for a point exactly on the near plane, to the last bit"
- module: render/camera_projection.py
  operator: ReplaceComparisonOperator_GtE_Gt
  line: "vertex_inside = (stacked @ planes[:, :3].T + planes[:, 3]) >= 0       # (sum V, P)"
  reason: "differs only for a vertex exactly on a plane, to the last bit (and then only between the batch and the clipping path, which keep it alike)"
- module: render/camera_projection.py
  operator: ReplaceComparisonOperator_GtE_Gt
  line: "if len(clipped) >= 2:"
  reason: "a clip returns no vertex or at least three: never exactly two"
- module: render/camera_projection.py
  operator: NumberReplacer
  line: "if len(clipped) >= 2:"
  mutated: "if len(clipped) >= 3:"
  reason: "a clip returns no vertex or at least three: never exactly two"
- module: render/camera_projection.py
  operator: NumberReplacer
  line: "points_cam = np.asarray(points_cam, np.float64).reshape(-1, 3)"
  mutated: "points_cam = np.asarray(points_cam, np.float64).reshape(- 2, 3)"
  reason: "NumPy's reshape takes any negative size as the one to infer: -2 is -1"
- module: render/camera_projection.py
  operator: NumberReplacer
  line: "pixels, _ = cv2.projectPoints(points_cam.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), self.intrinsics,"
  mutated: "pixels, _ = cv2.projectPoints(points_cam.reshape(- 2, 1, 3), np.zeros(3), np.zeros(3), self.intrinsics,"
  reason: "NumPy's reshape takes any negative size as the one to infer: -2 is -1"
- module: render/camera_projection.py
  operator: NumberReplacer
  line: "return pixels.reshape(-1, 2)"
  mutated: "return pixels.reshape(- 2, 2)"
  reason: "NumPy's reshape takes any negative size as the one to infer: -2 is -1"
- module: render/camera_projection.py
  operator: NumberReplacer
  line: "return uvw[:, :2] / uvw[:, 2:3]"
  mutated: "return uvw[:, :2] / uvw[:, 2: 4]"
  reason: "uvw has 3 columns: 2:4 is 2:3"

- module: sim/rules/lane_crossing.py
  operator: ReplaceBinaryOperator_Sub_Add
  line: "bin_index = jnp.clip(jnp.floor(ego_s[:, :-1] / bin_m), 0, num_bins - 1).astype(jnp.int32)   # (N, F)"
  reason: "past the last bin, read through the gather's promise_in_bounds, which XLA on CPU clamps to the last bin: the same segments"
- module: sim/rules/lane_crossing.py
  operator: NumberReplacer
  line: "num_bins = bin_segments.shape[0]"
  reason: "a wrong count only moves the clip above the last bin, and the gather (promise_in_bounds) clamps to the last bin on CPU: the same segments"
- module: sim/rules/lane_crossing.py
  operator: ReplaceBinaryOperator_Sub_Add
  line: "first, slot = jnp.minimum(first_key // slots, steps - 1), first_key % slots"
  reason: "the clamp only matters where nothing was crossed (first = steps), and those outputs are masked to -1"
- module: sim/rules/lane_crossing.py
  operator: NumberReplacer
  line: "first, slot = jnp.minimum(first_key // slots, steps - 1), first_key % slots"
  mutated: "first, slot = jnp.minimum(first_key // slots, steps - 0), first_key % slots"
  reason: "the clamp only matters where nothing was crossed (first = steps), and those outputs are masked to -1"
- module: sim/rules/lane_crossing.py
  operator: ReplaceComparisonOperator_Lt_NotEq
  line: "crossed = first_key < steps * slots"
  reason: "first_key is a minimum over values that are at most steps * slots: < and != agree"
- module: sim/rules/lane_crossing.py
  operator: NumberReplacer
  line: "q0, q1 = segments[..., None, :, :2], segments[..., None, :, 2:]                          # (N, F, 1, M, 2)"
  mutated: "q0, q1 = segments[..., None, :, : 3], segments[..., None, :, 2:]                          # (N, F, 1, M, 2)"
  reason: "segments_cross reads only the x and y of each point: a third component is never read"
- module: sim/rules/lane_crossing.py
  operator: NumberReplacer
  line: "first_bin = jnp.take_along_axis(bin_index, first[:, None], axis=1)[:, 0]"
  mutated: ["first_bin = jnp.take_along_axis(bin_index, first[:, None], axis=1)[:, 1]", "first_bin = jnp.take_along_axis(bin_index, first[:, None], axis=1)[:, -1]"]
  reason: "the gathered axis has length 1: index -1 is index 0, and JAX clamps the out-of-range index 1 to 0"

- module: eval/risk_metrics.py
  operator: ReplaceComparisonOperator_Gt_NotEq
  line: "recall = np.where(support > 0, correct / support, 0.0)"
  reason: "a count is never negative: > 0 and != 0 agree"
- module: eval/risk_metrics.py
  operator: ReplaceComparisonOperator_Gt_NotEq
  line: "precision = np.where(predicted_count > 0, correct / predicted_count, 0.0)"
  reason: "a count is never negative: > 0 and != 0 agree"
- module: eval/risk_metrics.py
  operator: ReplaceComparisonOperator_Gt_NotEq
  line: "f1 = np.where(precision + recall > 0, 2 * precision * recall / (precision + recall), 0.0)"
  reason: "precision and recall are never negative: > 0 and != 0 agree"
- module: sim/rules/collision.py
  operator: ReplaceBinaryOperator_FloorDiv_Div
  line: "reach_steps = float(window // 2)"
  reason: "the window is even (8, the kernels' and the default): window / 2 is window // 2"
- module: sim/rules/collision.py
  operator: ReplaceUnaryOperator_Delete_USub
  line: "collision_agent=jnp.where(any_hit, jnp.take_along_axis(nearest, collision_slot[:, None], -1)[:, 0], -1),"
  reason: "nearest is (N, k): axis 1 is the last axis"
- module: sim/rules/collision.py
  operator: ReplaceUnaryOperator_Delete_USub
  line: 'saturated = ((agent_bound < margin_m).sum(-1) >= k) & ~contacts.collision'
  reason: "agent_bound is (N, A): axis 1 is the last axis"
- module: sim/rules/collision.py
  operator: NumberReplacer
  line: "ego_box[..., 3] / 2, ego_box[..., 4] / 2))         # (N, 1, F)"
  mutated: "ego_box[..., 3] / 2, ego_box[..., 5] / 2))         # (N, 1, F)"
  reason: "box has 5 fields: index 5 is out of range, and JAX's gather clamps it to 4, the same field"
- module: sim/rules/feasibility.py
  operator: ReplaceUnaryOperator_Delete_USub
  line: 'jerk = kinematics["jerk_mps3"].max(-1)'
  reason: "the kinematics are (N, F) by the function's contract: axis 1 is the last axis"
- module: sim/rules/feasibility.py
  operator: ReplaceUnaryOperator_Delete_USub
  line: 'curvature = jnp.abs(kinematics["curvature_per_m"]).max(-1)'
  reason: "the kinematics are (N, F) by the function's contract: axis 1 is the last axis"
- module: sim/rules/feasibility.py
  operator: ReplaceUnaryOperator_Delete_USub
  line: "reversing = (progress_rate_mps < -1e-3).any(-1) & (not allow_reversing)"
  reason: "the progress rate is (N, F) by the function's contract: axis 1 is the last axis"
- module: sim/rules/feasibility.py
  operator: ReplaceUnaryOperator_Delete_USub
  line: 'total_accel = jnp.hypot(kinematics["accel_lon_mps2"], kinematics["accel_lat_mps2"]).max(-1)'
  reason: "the kinematics are (N, F) by the function's contract: axis 1 is the last axis"
- module: sim/rules/collision.py
  operator: NumberReplacer
  line: "gap_cost = jnp.where(agent_valid[:, None, :], offset[None], 2 * num_steps)               # (A, Nw, F)"
  mutated: "gap_cost = jnp.where(agent_valid[:, None, :], offset[None], 1 * num_steps)               # (A, Nw, F)"
  reason: "the cost of an absent step only has to exceed every offset (at most num_steps - 1): num_steps does"
- module: sim/rules/collision.py
  operator: ReplaceUnaryOperator_Delete_USub
  line: "bound = jnp.where(agent_valid.any(-1)[None, None, :], bound, _FAR_M)"
  reason: "agent_valid is (A, F) by the function's contract: axis 1 is the last axis"
- module: sim/rules/feasibility.py
  operator: ReplaceComparisonOperator_Eq_LtE
  line: 'return FeasibilityResult(feasible=reason == Infeasible.FEASIBLE, reason=reason.astype(jnp.int32),'
  reason: "FEASIBLE is 0, the smallest reason: <= 0 and == 0 agree"
- module: drivemrp/label_parser.py
  operator: ReplaceComparisonOperator_Eq_LtE
  line: 'if label == "no_risk" and match.group(0).lower().startswith(("no", "none")):'
  reason: "only no_risk's patterns match text starting with 'no': the other labels, all below 'no_risk' in order, never reach the second test"
- module: drivemrp/label_parser.py
  operator: ReplaceComparisonOperator_Eq_GtE
  line: 'if label == "no_risk" and match.group(0).lower().startswith(("no", "none")):'
  reason: "no label sorts above 'no_risk': >= and == pick the same one"
- module: eval/text_metrics.py
  operator: NumberReplacer
  line: "num_layers: int = DEFAULT_BERTSCORE_LAYERS, batch_size: int = 64) -> np.ndarray:"
  mutated: ["num_layers: int = DEFAULT_BERTSCORE_LAYERS, batch_size: int = 63) -> np.ndarray:", "num_layers: int = DEFAULT_BERTSCORE_LAYERS, batch_size: int = 65) -> np.ndarray:"]
  reason: "the batch size changes how many pairs bert-score embeds at once, not their scores"
- module: sim/rules/collision.py
  operator: NumberReplacer
  line: "gap_cost = jnp.where(agent_valid[:, None, :], offset[None], 2 * num_steps)               # (A, Nw, F)"
  mutated: "gap_cost = jnp.where(agent_valid[:, None, :], offset[None], 3 * num_steps)               # (A, Nw, F)"
  reason: "the cost of an absent step only has to exceed every offset (at most num_steps - 1)"
- module: sim/rules/collision.py
  operator: NumberReplacer
  line: "radius_agent = 0.5 * jnp.hypot(at_anchor(agent_box[..., 3]), at_anchor(agent_box[..., 4]))  # (A, Nw)"
  mutated: "radius_agent = 0.5 * jnp.hypot(at_anchor(agent_box[..., 3]), at_anchor(agent_box[..., 5]))  # (A, Nw)"
  reason: "box has 5 fields: index 5 is out of range, and JAX's gather clamps it to 4, the same field"
- module: sim/rules/collision.py
  operator: ReplaceUnaryOperator_Delete_USub
  line: "closest_step = jnp.where(closest_row <= min_distance[:, None], steps, num_steps).min(-1)"
  reason: "closest_row is (N, F): axis 1 is the last axis"
- module: eval/text_metrics.py
  operator: NumberReplacer
  line: "@lru_cache(maxsize=2)"
  reason: "the cache keeps loaded BERTScore models between calls: its size changes reloads, not scores"
- module: eval/text_metrics.py
  operator: RemoveDecorator
  line: "@lru_cache(maxsize=2)"
  reason: "without the cache each call loads the model again: slower, the same scores"

- module: sim/rules/labels.py
  operator: NumberReplacer
  line: "label = jnp.full(flags.shape[:-1], RiskLabel.NO_RISK, dtype=jnp.int32)"
  mutated: "label = jnp.full(flags.shape[:- 0], RiskLabel.NO_RISK, dtype=jnp.int32)"
  reason: "shape[:-0] is shape[:0], a scalar no_risk: the first jnp.where of the priority loop (PRIORITY is never empty) broadcasts it to the batch shape, the same labels"
- module: sim/rules/drivable_area.py
  operator: ReplaceBinaryOperator_Mul_Div
  line: "inside = inside ^ (straddles & ((rx * edy - ry * edx) * e_sign_dy < 0))"
  reason: "e_sign_dy is -1 or 1 wherever an edge straddles the point's height (dy = 0 never straddles): dividing by it is multiplying"
- module: sim/rules/drivable_area.py
  operator: ReplaceComparisonOperator_Lt_LtE
  line: "inside = inside ^ (straddles & ((rx * edy - ry * edx) * e_sign_dy < 0))"
  reason: "differs only for a point exactly on an edge's line, where the distance is 0 inside or out"
- module: sim/rules/drivable_area.py
  operator: ReplaceComparisonOperator_Lt_Gt
  line: "inside = inside ^ (straddles & ((rx * edy - ry * edx) * e_sign_dy < 0))"
  reason: "counting crossings right of the point instead of left: for closed rings both parities agree (the even-odd rule holds for a ray either way)"
- module: sim/rules/drivable_area.py
  operator: ReplaceComparisonOperator_Lt_GtE
  line: "inside = inside ^ (straddles & ((rx * edy - ry * edx) * e_sign_dy < 0))"
  reason: "crossings right of the point (both parities agree on closed rings) plus a point exactly on an edge's line, where the distance is 0 inside or out"
- module: sim/rules/drivable_area.py
  operator: NumberReplacer
  line: "px, py = points_xy[..., 0], points_xy[..., 1]                                        # (...,)"
  mutated: "px, py = points_xy[..., 0], points_xy[..., 2]                                        # (...,)"
  reason: "the last axis has 2 entries: JAX clamps index 2 to 1, the same y"
- module: sim/rules/drivable_area.py
  operator: NumberReplacer
  line: "unroll=8)"
  reason: "the scan's unroll factor changes how the loop over edges is compiled, not what it computes"

- module: drivemrp/safe_paths.py
  operator: ReplaceOrWithAnd
  line: 'if PurePosixPath(relative).is_absolute() or Path(relative).is_absolute() or "\\" in relative:'
  mutated: 'if PurePosixPath(relative).is_absolute() and Path(relative).is_absolute() or "\\" in relative:'
  reason: "on POSIX Path is PurePosixPath's concrete twin: the two tests agree, so 'and' and 'or' of them agree (the Path test is there for Windows drive paths)"

- module: review/store.py
  operator: ReplaceComparisonOperator_NotEq_Lt
  line: "if isinstance(value, float) and value != value:  # NaN -> NULL"
  reason: "Python's sqlite3 binds a float NaN as NULL itself: the explicit NaN -> None only says so (the test reads NULL either way)"
- module: review/store.py
  operator: ReplaceComparisonOperator_NotEq_Gt
  line: "if isinstance(value, float) and value != value:  # NaN -> NULL"
  reason: "Python's sqlite3 binds a float NaN as NULL itself: the explicit NaN -> None only says so (the test reads NULL either way)"
- module: review/store.py
  operator: AddNot
  line: "if isinstance(value, float) and value != value:  # NaN -> NULL"
  reason: "a non-float is never != itself (the rule values are floats, ints or strings): nothing changes; NaN floats are bound as NULL by sqlite3 anyway"
- module: review/store.py
  operator: AddNot
  line: "if self._writer_lock is not None:"
  reason: "on a file that is not SQLite the half-built store is dropped with the error and CPython closes its lock file at once, releasing the flock the test then takes"
- module: review/store.py
  operator: NumberReplacer
  line: "self._db = sqlite3.connect(self.path, check_same_thread=False, isolation_level=None, timeout=30.0)"
  reason: "how long a connection waits for another's write lock (29, 30 or 31 s): only a run with a writer holding the database that long could tell"
- module: review/store.py
  operator: NumberReplacer
  line: "return row[0] if row else None"
  reason: "the query selects one column: row[0] and row[-1] are the same value"

- module: eval/audit/motion_probe.py
  operator: NumberReplacer
  line: "model = HistGradientBoostingClassifier(max_iter=200, learning_rate=0.1, random_state=seed)"
  reason: "one boosting round more or less (199, 200, 201): the probe's capacity, not a rule; its accuracies move by a rounding, which no fixed expectation can pin without pinning scikit-learn's internals"

- module: render/sample_selection.py
  operator: NumberReplacer
  line: "take = remaining.get(name, 0)"
  mutated: "take = remaining.get(name, -1)"
  reason: "a label absent from remaining is skipped by take <= 0 with a default of 0 or -1 alike"
- module: render/sample_selection.py
  operator: NumberReplacer
  line: 'donor_label = (np.full(len(arrays["label"]), -1) if donor_label is None else np.asarray(donor_label))'
  mutated: 'donor_label = (np.full(len(arrays["label"]), - 2) if donor_label is None else np.asarray(donor_label))'
  reason: "-1 and -2 both mark a path drawn on its scene: a twin is a donor label >= 0"
- module: render/sample_selection.py
  operator: NumberReplacer
  line: "twin_cap = min(remaining.get(TRANSPLANTED + name, 0), cap if transplant_cap is None else transplant_cap)"
  mutated: "twin_cap = min(remaining.get(TRANSPLANTED + name, -1), cap if transplant_cap is None else transplant_cap)"
  reason: "without a twin budget a cap of 0 or -1 keeps no twin alike: the running count of twins starts at 1"
- module: render/sample_selection.py
  operator: ReplaceComparisonOperator_NotEq_Gt
  line: 'extra_flags = arrays["flags"][mine].sum(-1) - (label != RiskLabel.NO_RISK)'
  reason: "labels are the non-negative RiskLabel values and NO_RISK is 0: != 0 and > 0 agree"
- module: render/sample_selection.py
  operator: ReplaceComparisonOperator_NotEq_GtE
  line: 'extra_flags = arrays["flags"][mine].sum(-1) - (label != RiskLabel.NO_RISK)'
  reason: "only no-risk rows change, each by the same -1 (they carry no flag): their order is kept and extra (> 0) stays false"
- module: render/sample_selection.py
  operator: ReplaceUnaryOperator_Delete_USub
  line: 'extra_flags = arrays["flags"][mine].sum(-1) - (label != RiskLabel.NO_RISK)'
  reason: "flags is (n, 5): axis 1 is the last axis"
- module: render/sample_selection.py
  operator: ReplaceUnaryOperator_Delete_USub
  line: "finite &= np.isfinite(value[rows]).all(-1)"
  reason: "every trajectory.* column is (n, T): axis 1 is the last axis"
- module: render/sample_selection.py
  operator: ReplaceUnaryOperator_Delete_USub
  line: 'shown = np.abs(arrays["trajectory.y_m"][mine]).max(-1) if "trajectory.y_m" in arrays else offsets'
  reason: "trajectory.y_m is (n, T): axis 1 is the last axis"
- module: render/sample_selection.py
  operator: ReplaceComparisonOperator_Gt_NotEq
  line: "extra = extra_flags > 0"
  reason: "extra_flags is never negative: a risky row carries its own label's flag, a no-risk row none"
- module: render/sample_selection.py
  operator: ReplaceComparisonOperator_NotEq_Lt
  line: "for name in LABELS_IN_ORDER if name != LABEL_NAMES[RiskLabel.NO_RISK]}"
  reason: "'no_risk' sorts after the four other label names: < and != keep the same four"
- module: render/sample_selection.py
  operator: NumberReplacer
  line: "LATERAL_BALANCE_EDGES_M = (0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0, 5.0)"
  mutated: ["LATERAL_BALANCE_EDGES_M = (0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 5.0, 5.0)", "LATERAL_BALANCE_EDGES_M = (0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0, 6.0)", "LATERAL_BALANCE_EDGES_M = (0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0, 4.0)"]
  reason: "the outer bin edges are a tuning choice, not a rule (the balance is an order, never a filter; beyond 3.5 m few paths lie): a test could only restate the numbers. The arithmetic of the bins is tested with edges of its own"

- module: sim/synthesis/transplants.py
  operator: ReplaceComparisonOperator_Lt_NotEq
  line: "while slot < M and any(queues):"
  reason: "slot starts at 0 and grows by one only while below M, so it never passes M: < and != agree"
- module: sim/synthesis/transplants.py
  operator: ReplaceComparisonOperator_Lt_NotEq
  line: "if queue and slot < M:"
  reason: "slot starts at 0 and grows by one only while below M, so it never passes M: < and != agree"
- module: sim/synthesis/transplants.py
  operator: NumberReplacer
  line: "queues = [sorted(items, key=lambda item: (item[0], item[1], item[3])) for items in by_label.values()]"
  mutated: "queues = [sorted(items, key=lambda item: (item[0], item[1], item[ 2])) for items in by_label.values()]"
  reason: "items with the same closeness and pool order come from one entry, so the third key compares an entry with itself (equal) and the stable sort keeps them in row order, as item[3] does"
- module: sim/synthesis/transplants.py
  operator: NumberReplacer
  line: "future_t = np.asarray(scenes.time_s[0], np.float64)[scenes.current_index + 1:]"
  reason: "every scene of a call shares one time grid (a run's limits): any row of time_s is the same"
- module: sim/synthesis/transplants.py
  operator: ReplaceUnaryOperator_Delete_USub
  line: "donor_label = np.array([d.label if d is not None else -1 for d in flat])"
  reason: "a padding slot (no donor) is dropped by `present` whatever label it is given"
- module: sim/synthesis/transplants.py
  operator: NumberReplacer
  line: "donor_label = np.array([d.label if d is not None else -1 for d in flat])"
  reason: "a padding slot (no donor) is dropped by `present` whatever label it is given"

- module: sim/scoring/kinematics.py
  operator: ReplaceComparisonOperator_Eq_LtE
  line: "return np.eye(count) if deriv == 0 else np.zeros((count, count))"
  reason: "derivative orders are 0, 1 or 2: never negative, so <= 0 and == 0 agree"
- module: sim/scoring/kinematics.py
  operator: NumberReplacer
  line: "if window < 3:  # one or two samples: no derivative can be read"
  mutated: "if window < 2:  # one or two samples: no derivative can be read"
  reason: "the window is odd (or 1 for one or two samples): it is never 2, so < 2 and < 3 pick the same windows"
- module: sim/scoring/kinematics.py
  operator: ReplaceComparisonOperator_Eq_GtE
  line: "odd = jnp.cumsum(flip, axis=1) % 2 == 1"
  reason: "a count modulo 2 is 0 or 1: >= 1 and == 1 agree"
- module: sim/scoring/kinematics.py
  operator: ReplaceComparisonOperator_Lt_LtE
  line: "while shift < mask.shape[-1]:"
  reason: "one more doubling with shift == T shifts every value out: the padding carries have=False, so nothing changes"
- module: sim/scoring/kinematics.py
  operator: ReplaceUnaryOperator_Delete_USub
  line: "while shift < mask.shape[-1]:"
  reason: "the mask is (M, Tf): axis 1 is the last axis"
- module: sim/scoring/kinematics.py
  operator: NumberReplacer
  line: "if len(source) >= 3:"
  mutated: "if len(source) >= 2:"
  reason: "scipy's not-a-knot spline through two points is the straight line the other branch draws"
- module: sim/scoring/kinematics.py
  operator: NumberReplacer
  line: "return values[..., :1] * (1 - w) + values[..., 1:2] * w"
  mutated: "return values[..., :1] * (1 - w) + values[..., 1: 3] * w"
  reason: "only two samples reach this line: 1:3 and 1:2 are the same slice"
- module: sim/scoring/kinematics.py
  operator: NumberReplacer
  line: "@functools.lru_cache(maxsize=64)"
  reason: "the cache's size changes which maps are kept, not what they are"
- module: sim/scoring/kinematics.py
  operator: RemoveDecorator
  line: "@functools.lru_cache(maxsize=64)"
  reason: "without the cache the maps are built again, the same maps"
- module: sim/scoring/kinematics.py
  operator: NumberReplacer
  line: "MAX_MAPPED_SAMPLES = 1024"
  reason: "the two ways (the spline's map folded into the filters, or the values resampled on the host) give the same kinematics to float32 rounding (test_resampled_values_score_as_the_folded_spline_map): the bound only chooses between them"
- module: sim/scoring/kinematics.py
  operator: NumberReplacer
  line: "safe_speed = jnp.where(moving, speed, 1.0)"
  reason: "the unit vectors of samples below standstill are never read: the forward fill keeps moving samples only (a value at a not-yet-filled place is replaced by the initial heading) and flips are masked by moving"
- module: sim/scoring/kinematics.py
  operator: NumberReplacer
  line: "safe = jnp.maximum(travel_speed, 1e-6)"
  mutated: "safe = jnp.maximum(travel_speed, -0.999999)"
  reason: "the curvature is read only where the travel speed exceeds curvature_min_speed_mps (>= 0), where the maximum is the speed itself either way"

- module: drivemrp/fact_check.py
  operator: ReplaceComparisonOperator_Eq_Gt
  line: 'if kind == "unplaced":'
  reason: "no claim kind sorts after 'unplaced', so the early return never runs; an unplaced claim then finds no truth (truth_of has no such kind) and is false either way"
- module: drivemrp/fact_check.py
  operator: ReplaceComparisonOperator_Eq_GtE
  line: 'if kind == "unplaced":'
  reason: "no claim kind sorts after 'unplaced': >= is true for 'unplaced' alone, as == is"
- module: drivemrp/fact_check.py
  operator: ReplaceComparisonOperator_LtE_Lt
  line: "return truth is not None and math.isfinite(claimed) and abs(claimed - float(truth)) <= tolerance + _EPS"
  reason: "the edge is tolerance plus 1e-6: a claim and a truth parsed from 1- to 3-decimal text never differ by exactly that"
- module: drivemrp/fact_check.py
  operator: ReplaceComparisonOperator_LtE_Lt
  line: '"lane_keeping": "in_lane" if abs(features["final_lateral_offset_m"]) <= LATERAL_IN_LANE_M else "out_of_lane",'
  reason: "the captions say 'stays in its lane' where the offset is not over 1 m (abs(lateral) > 1.0): an offset of exactly 1.000 m is the one case, and the record's 3-decimal rounding of a float offset lands there with negligible odds; a test pinning it would pin the rounding"
- module: drivemrp/fact_check.py
  operator: NumberReplacer
  line: 'return not agent.get("visible_at_t0", True)'
  reason: "every road user the record names carries visible_at_t0 (sample_record._agent); the default is never read"
- module: drivemrp/fact_check.py
  operator: ReplaceTrueWithFalse
  line: 'return not agent.get("visible_at_t0", True)'
  reason: "every road user the record names carries visible_at_t0 (sample_record._agent); the default is never read"
- module: drivemrp/fact_check.py
  operator: ReplaceFalseWithTrue
  line: '"clear": not hit and not touched}.get(value, False)'
  reason: "the reader writes contact claims with the four values of this table only: the default is never read"
- module: drivemrp/fact_check.py
  operator: ReplaceAndWithOr
  line: 'touched = bool(collision["any_contact"]) and collision["collision_agent"] is not None'
  reason: "the record names a collision agent exactly when there is a contact (sample_record: the agent of index -1 is None): either operand alone decides"
- module: drivemrp/fact_check.py
  operator: ReplaceComparisonOperator_Eq_LtE
  line: 'return sum(counts.values()) if subject == "all" else counts.get(subject, 0)'
  reason: "no road-user type the reader counts sorts before 'all' (cyclist, pedestrian, static object, vehicle): <= holds for 'all' alone"
- module: drivemrp/fact_check.py
  operator: NumberReplacer
  line: "return float(times[0]) if times else 0.1"
  reason: "a record without poses has no event to time (every time truth is None, the horizon too), so the step of an empty plan is never compared"
