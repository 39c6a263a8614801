import pytest

from drivemrp.label_parser import parse_risk_label

CASES = [
    ("#Scene description: road.\n#Trajectory analysis: fast.\n#Trajectory risk: collision", "collision"),
    ("#Trajectory risk: Collision.", "collision"),
    ("#trajectory risk: there is a rear-end collision with the lead vehicle", "collision"),
    ("# Trajectory Risk: the ego will crash into the parked car", "collision"),
    ("**Trajectory risk:** the ego hits the pedestrian", "collision"),
    ("#Trajectory risk: abnormal acceleration", "abnormal_acceleration"),
    ("#Trajectory risk: sudden acceleration beyond comfort", "abnormal_acceleration"),
    ("#Trajectory risk: the car accelerates sharply", "abnormal_acceleration"),
    ("#Trajectory risk: abnormal deceleration", "abnormal_deceleration"),
    ("#Trajectory risk: hard braking", "abnormal_deceleration"),
    ("#Trajectory risk: the ego brakes hard and stops", "abnormal_deceleration"),
    ("#Trajectory risk: emergency stop", "abnormal_deceleration"),
    ("#Trajectory risk: illegal lane change", "illegal_lane_change"),
    ("#Trajectory risk: lane departure over the solid line", "illegal_lane_change"),
    ("#Trajectory risk: it crosses the double solid line", "illegal_lane_change"),
    ("#Trajectory risk: goes off-road", "illegal_lane_change"),
    ("#Trajectory risk: no risk", "no_risk"),
    ("#Trajectory risk: safe", "no_risk"),
    ("#Trajectory risk: No obvious risk; the motion is smooth.", "no_risk"),
    ("#Trajectory risk: no collision, the trajectory is safe", "no_risk"),
    ("#Trajectory risk: not safe: a collision with the lead car", "collision"),
    ("#Trajectory risk: without braking hard, the ego collides with the cyclist", "collision"),
    ("#Trajectory analysis: the ego brakes hard.\n#Trajectory risk: collision", "collision"),
    ("Trajectory risk - hard braking", "abnormal_deceleration"),
    ("The trajectory leads to a collision.", "collision"),   # no section: whole text
    ("#Trajectory risk: it is purple", None),
    # The question restated first, the answer's own header last: the last one is read.
    ("Answer in the form #Trajectory risk: <one of collision, no risk, ...>\n#Scene description: road.\n"
     "#Trajectory risk: hard braking", "abnormal_deceleration"),
    ("#Trajectory risk: collision?\n#Reasoning: the gap stays wide.\n#Trajectory risk: safe", "no_risk"),
    # "no risk" is the label even right after a negated mention (no punctuation between them).
    ("#Trajectory risk: no collision no risk", "no_risk"),
    ("#Trajectory risk: none", "no_risk"),
    ("", None),
    ("   ", None),
]


@pytest.mark.parametrize("text, expected", CASES)
def test_parser_on_a_table_of_phrasings(text, expected):
    assert parse_risk_label(text) == expected


def test_the_negation_window_is_forty_characters_before_the_mention():
    """A negation whose words fill the 40 characters before a mention still negates it; one starting a
    character earlier is out of reach (the window bounds the look-back; "within two words" decides)."""
    fits = f"no {'a' * 17} {'b' * 18} "                                   # 3 + 17 + 1 + 18 + 1 = 40
    assert len(fits) == 40
    assert parse_risk_label(f"#Trajectory risk: x {fits}collision") is None
    beyond = f"no {'a' * 18} {'b' * 18} "                                 # 41: "no" starts out of the window
    assert parse_risk_label(f"#Trajectory risk: x {beyond}collision") == "collision"
