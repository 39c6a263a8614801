# Mutation testing (scripts/test.sh --mutation): what cosmic-ray mutates and which tests must notice.
#
# Each target names the modules to mutate and the pytest arguments of the tests that cover them
# (the fast, exact ones: a mutant costs one run of these, stopped at the first failure).
#
# Operators: cosmic-ray's, narrowed as mutmut narrows its own: arithmetic swapped within its kind
# (+ <-> -, * <-> /, ** -> *, // -> /, % -> //), & <-> | and ^ -> | (the rules' logic on bool arrays),
# every comparison swap but Is / IsNot (the boundary bugs), deleted unary operators, number
# replacement (+1 / -1 on every literal), and/or, True/False, break/continue, zero-iteration loops,
# removed decorators. Left out: + -> << and its kin (on float arrays they raise at once and only
# inflate the score), Is / IsNot on arrays, unary + / ~ / not for a minus.
exclude-operators:
  - "core/ReplaceBinaryOperator_(?!(Add_Sub|Sub_Add|Mul_Div|Div_Mul|Pow_Mul|FloorDiv_Div|Mod_FloorDiv|BitAnd_BitOr|BitOr_BitAnd|BitXor_BitOr)$)"
  - "core/ReplaceComparisonOperator_(\\w+_)?(Is|IsNot)(_\\w+)?$"
  - "core/ReplaceUnaryOperator_(?!Delete_)"

targets:
# (largest first: with --jobs, each worker takes the next target when it is free)
  - name: collision
    modules: [sim/rules/collision.py]
    # the quick exact cases first: with -x most mutants stop at the first of them
    tests: [tests/sim/test_rules.py::test_touching_is_not_a_collision_without_margin, tests/sim/test_rules.py::test_contact_margin_just_under_on_and_over, tests/sim/test_rules.py::test_no_valid_agent_means_no_closest_agent, tests/sim/test_rules.py::test_prefilter_bound_value, tests/sim/test_rules.py::test_only_steps_both_ego_and_agent_have_are_checked, tests/sim/test_rules.py::test_saturation_counts_the_agents_that_might_touch, tests/sim/test_rules.py::test_prefilter_never_drops_a_collision_it_does_not_flag, tests/sim/test_rules.py::test_collision_rule_agrees_with_shapely, tests/sim/test_rules.py::test_collision_prefilter_keeps_the_answer, tests/sim/test_rules.py::test_prefilter_bound_never_exceeds_the_true_distance]
  - name: drivable_area
    modules: [sim/rules/drivable_area.py]
    tests: [tests/sim/test_rules.py, -k, "drivable"]
  - name: camera_projection
    modules: [render/camera_projection.py]
    tests: [tests/render/test_camera_projection.py]
  - name: collision_class
    modules: [sim/rules/collision_class.py]
    tests: [tests/sim/test_collision_class.py]
  - name: lane_crossing
    modules: [sim/rules/lane_crossing.py]
    tests: [tests/sim/test_rules.py, -k, "line_crossing or empty_slots"]
  - name: longitudinal
    modules: [sim/rules/longitudinal.py]
    tests: [tests/sim/test_rules.py, -k, "longitudinal or sustained or run_lengths or start_steps or zero_duration"]
  - name: risk_metrics
    modules: [eval/risk_metrics.py]
    tests: [tests/eval/test_metrics_and_report.py, -k, "risk_metrics"]
  - name: rules_config
    modules: [sim/rules/config.py]
    tests: [tests/core/test_rules_config.py]
  - name: feasibility
    modules: [sim/rules/feasibility.py]
    tests: [tests/sim/test_feasibility.py]
  - name: label_parser
    modules: [drivemrp/label_parser.py]
    tests: [tests/core/test_label_parser.py]
  - name: labels
    modules: [sim/rules/labels.py, drivemrp/risk_labels.py]
    tests: [tests/sim/test_rules.py, -k, "label or priority", tests/core/test_label_parser.py]
  - name: text_metrics
    modules: [eval/text_metrics.py]
    tests: [tests/eval/test_metrics_and_report.py, -k, "rouge or bertscore"]
  - name: frames
    modules: [sim/frames.py]
    tests: [tests/sim/test_frames.py]
  - name: type_mapping
    modules: [sim/sources/av2/type_mapping.py, sim/sources/nuplan/type_mapping.py]
    tests: [tests/sim/test_type_mapping.py]
  - name: safe_paths
    modules: [drivemrp/safe_paths.py]
    tests: [tests/core/test_safe_paths.py]
  - name: sample_selection
    modules: [render/sample_selection.py]
    tests: [tests/render/test_sample_selection.py, tests/render/test_synth_job.py, -k, "not synth_job or quotas or splits_by_log or non_finite or selected_first or budget or transplanted_twins_fill or lateral_balance"]
  - name: transplants
    modules: [sim/synthesis/transplants.py]
    tests: [tests/sim/test_transplants.py]
  - name: review_store
    modules: [review/store.py]
    tests: [tests/review/test_review_store.py]
  - name: scoring_kinematics
    modules: [sim/scoring/kinematics.py]
    tests: [tests/sim/test_scoring_kinematics.py, tests/sim/test_scoring.py, -k, "not test_scoring.py or standstill or backs_up or resampling or shorter_horizon or 200000_poses or folded_spline"]
  - name: motion_probe
    modules: [eval/audit/motion_probe.py]
    tests: [tests/eval/test_motion_probe.py]
  - name: fact_check
    modules: [drivemrp/fact_check.py]
    # the hand-written record's claims (each kind true and false at its tolerance); the synthesized captions'
    # tests need a JAX compile per run and add no case these lack
    tests: [tests/eval/test_fact_score.py, -k, "not template_captions and not one_number_changed and not record_is_not_changed"]
