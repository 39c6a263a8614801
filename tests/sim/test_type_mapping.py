"""Every category and mark the source datasets define, with the type the rules must see, written out from
their own definitions (av2-api, nuplan-devkit), and checked to cover what the real files hold."""

import pytest

from drivemrp.sim.scene.model import AgentType, LineType
from drivemrp.sim.sources.av2.type_mapping import category_agent_type, lane_mark_type, object_agent_type
from drivemrp.sim.sources.nuplan.type_mapping import CATEGORY_TYPES, DEFAULT_STOP_LINE_TYPES, STOP_LINE_TYPES
from tests.conftest import SHARED_DATA

AV2 = SHARED_DATA / "av2"
V, P, B, S = AgentType.VEHICLE, AgentType.PEDESTRIAN, AgentType.BICYCLE, AgentType.STATIC_OBJECT

# Every LaneMarkType of av2-api (av2/map/lane_segment.py), with the type the rules must see.
AV2_LANE_MARKS = {
    "DASH_SOLID_YELLOW": LineType.SOLID, "DASH_SOLID_WHITE": LineType.SOLID, "DASHED_WHITE": LineType.DASHED,
    "DASHED_YELLOW": LineType.DASHED, "DOUBLE_SOLID_YELLOW": LineType.DOUBLE_SOLID,
    "DOUBLE_SOLID_WHITE": LineType.DOUBLE_SOLID, "DOUBLE_DASH_YELLOW": LineType.DASHED,
    "DOUBLE_DASH_WHITE": LineType.DASHED, "SOLID_YELLOW": LineType.SOLID, "SOLID_WHITE": LineType.SOLID,
    "SOLID_DASH_WHITE": LineType.SOLID, "SOLID_DASH_YELLOW": LineType.SOLID, "SOLID_BLUE": LineType.SOLID,
    "NONE": LineType.VIRTUAL, "UNKNOWN": LineType.VIRTUAL,
}

# av2-api's AnnotationCategories (av2/datasets/sensor/constants.py): those that move on their own are agents.
AV2_CATEGORIES = {
    "ANIMAL": S, "ARTICULATED_BUS": V, "BICYCLE": B, "BICYCLIST": B, "BOLLARD": S, "BOX_TRUCK": V, "BUS": V,
    "CONSTRUCTION_BARREL": S, "CONSTRUCTION_CONE": S, "DOG": P, "LARGE_VEHICLE": V, "MESSAGE_BOARD_TRAILER": V,
    "MOBILE_PEDESTRIAN_CROSSING_SIGN": S, "MOTORCYCLE": B, "MOTORCYCLIST": B, "OFFICIAL_SIGNALER": P,
    "PEDESTRIAN": P, "RAILED_VEHICLE": V, "REGULAR_VEHICLE": V, "SCHOOL_BUS": V, "SIGN": S, "STOP_SIGN": S,
    "STROLLER": P, "TRAFFIC_LIGHT_TRAILER": V, "TRUCK": V, "TRUCK_CAB": V, "VEHICULAR_TRAILER": V,
    "WHEELCHAIR": P, "WHEELED_DEVICE": B, "WHEELED_RIDER": B,
}

# av2-api's motion-forecasting ObjectType (av2/datasets/motion_forecasting/data_schema.py).
AV2_OBJECT_TYPES = {"vehicle": V, "pedestrian": P, "motorcyclist": B, "cyclist": B, "bus": V, "static": S,
                    "background": S, "construction": S, "riderless_bicycle": S, "unknown": S}

# nuPlan's category.name values and the devkit's TrackedObjectType split into agents and static objects
# (docs/nuplan-format.md); StopLineType by stop_polygon_type_fid.
NUPLAN_CATEGORIES = {"vehicle": V, "pedestrian": P, "bicycle": B, "traffic_cone": S, "barrier": S,
                     "czone_sign": S, "generic_object": S}
NUPLAN_STOP_LINE_TYPES = {"ped_crossing": 0, "stop_sign": 1, "traffic_light": 2, "turn_stop": 3, "yield": 4,
                          "unknown": 5}


def test_every_av2_lane_mark_reads_as_its_line_type():
    assert {mark: lane_mark_type(mark) for mark in AV2_LANE_MARKS} == AV2_LANE_MARKS
    assert lane_mark_type(None) == LineType.VIRTUAL and lane_mark_type("") == LineType.VIRTUAL
    assert lane_mark_type("dashed_white") == LineType.DASHED       # spelt in lower case by some exports


def test_every_av2_category_reads_as_its_agent_type():
    assert {c: category_agent_type(c) for c in AV2_CATEGORIES} == AV2_CATEGORIES


def test_every_av2_forecasting_object_type_reads_as_its_agent_type():
    assert {t: object_agent_type(t) for t in AV2_OBJECT_TYPES} == AV2_OBJECT_TYPES


def test_nuplan_categories_and_stop_lines():
    assert CATEGORY_TYPES == NUPLAN_CATEGORIES
    assert STOP_LINE_TYPES == NUPLAN_STOP_LINE_TYPES
    assert DEFAULT_STOP_LINE_TYPES == ("stop_sign", "traffic_light")


@pytest.mark.real_data(AV2, "the AV2 logs")
def test_the_real_av2_files_hold_only_known_names():
    import json

    import pyarrow.feather as feather
    import pyarrow.parquet as parquet

    for path in AV2.glob("*/map/log_map_archive_*.json"):
        segments = json.loads(path.read_text())["lane_segments"].values()
        assert {s[f"{side}_lane_mark_type"] for s in segments for side in ("left", "right")} <= set(AV2_LANE_MARKS)
    categories = set()
    for path in AV2.glob("*/annotations*.feather"):
        categories |= set(feather.read_table(path, columns=["category"]).column("category").to_pylist())
    assert categories - {"EGO_VEHICLE"} <= set(AV2_CATEGORIES) and len(categories) > 5
    for path in AV2.glob("forecasting_*/scenario_*.parquet"):
        types = set(parquet.read_table(path, columns=["object_type"]).column("object_type").to_pylist())
        assert types <= set(AV2_OBJECT_TYPES)
