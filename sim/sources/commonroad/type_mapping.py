"""CommonRoad's enums -> the scene format's line, agent and drivable types.

Every member of commonroad-io's ``LineMarking``, ``ObstacleType`` and ``LaneletType`` is listed (a test checks
that none is missing), by name, so that this module imports without the library.

Line markings: the dashed kinds (``BROAD_DASHED``, ``DASHED_DASHED``) may be crossed; the solid kinds may not;
``SOLID_SOLID`` is a double solid; a mixed ``SOLID_DASHED`` / ``DASHED_SOLID`` reads as solid (the conservative
reading: one side may not cross, as for Argoverse 2's ``SOLID_DASH_*``); kerbs are road edges; ``UNKNOWN`` and
``NO_MARKING`` are virtual (no rule fires on them). A lanelet boundary with no lanelet beside it, outside an
intersection (and, the reader checks, along the drivable area's outline) is a road edge whatever its paint (the
carriageway ends there).
"""

from __future__ import annotations

from drivemrp.sim.scene.model import AgentType, LineType

LINE_MARKING_TYPES = {
    "DASHED": LineType.DASHED, "BROAD_DASHED": LineType.DASHED, "DASHED_DASHED": LineType.DASHED,
    "SOLID": LineType.SOLID, "BROAD_SOLID": LineType.SOLID,
    "SOLID_SOLID": LineType.DOUBLE_SOLID,
    "SOLID_DASHED": LineType.SOLID, "DASHED_SOLID": LineType.SOLID,
    "CURB": LineType.ROAD_EDGE, "LOWERED_CURB": LineType.ROAD_EDGE,
    "UNKNOWN": LineType.VIRTUAL, "NO_MARKING": LineType.VIRTUAL,
}

# How strictly a line binds, for a boundary two lanelets share and describe differently: the stricter wins.
LINE_STRICTNESS = (LineType.VIRTUAL, LineType.DASHED, LineType.SOLID, LineType.DOUBLE_SOLID, LineType.ROAD_EDGE)

OBSTACLE_AGENT_TYPES = {
    "CAR": AgentType.VEHICLE, "TRUCK": AgentType.VEHICLE, "BUS": AgentType.VEHICLE, "TAXI": AgentType.VEHICLE,
    "PRIORITY_VEHICLE": AgentType.VEHICLE, "PARKED_VEHICLE": AgentType.VEHICLE, "TRAIN": AgentType.VEHICLE,
    "BICYCLE": AgentType.BICYCLE, "MOTORCYCLE": AgentType.BICYCLE,
    "PEDESTRIAN": AgentType.PEDESTRIAN,
    "CONSTRUCTION_ZONE": AgentType.STATIC_OBJECT, "PILLAR": AgentType.STATIC_OBJECT,
    "MEDIAN_STRIP": AgentType.STATIC_OBJECT, "UNKNOWN": AgentType.STATIC_OBJECT,
    "ROAD_BOUNDARY": None, "BUILDING": None,   # not on the road: left out (the map's edges bound the road)
}

# Heights (m) the XML does not record; the BEV and camera views draw boxes this tall.
ESTIMATED_HEIGHT_M = {AgentType.VEHICLE: 1.6, AgentType.BICYCLE: 1.7, AgentType.PEDESTRIAN: 1.75,
                      AgentType.STATIC_OBJECT: 1.0}

# The recorded vehicles a scene may be built around (the ego): those that drive on their own.
EGO_OBSTACLE_TYPES = ("CAR", "TRUCK", "BUS", "TAXI", "PRIORITY_VEHICLE")

# Lanelet types: lanes (centrelines) and the drivable area; crosswalks; the rest (sidewalks, bicycle lanes,
# borders, restricted areas) is neither.
LANE_TYPES = ("URBAN", "COUNTRY", "HIGHWAY", "DRIVE_WAY", "MAIN_CARRIAGE_WAY", "ACCESS_RAMP", "EXIT_RAMP",
              "BUS_LANE", "INTERSTATE", "INTERSECTION", "UNKNOWN")
DRIVABLE_ONLY_TYPES = ("SHOULDER", "PARKING", "BUS_STOP")
CROSSWALK_TYPES = ("CROSSWALK",)
OFF_ROAD_TYPES = ("SIDEWALK", "BICYCLE_LANE", "BORDER", "RESTRICTED", "RESTRICTED_AREA")


def line_type(marking_name: str, has_neighbour: bool, in_intersection: bool) -> LineType:
    """A lanelet side's line type from its ``LineMarking`` name and whether a lanelet lies beside it."""
    if not has_neighbour and not in_intersection:
        return LineType.ROAD_EDGE
    return LINE_MARKING_TYPES[marking_name]


def stricter(a: LineType, b: LineType) -> LineType:
    return max(a, b, key=LINE_STRICTNESS.index)


def lanelet_role(type_names: set[str]) -> str:
    """``lane``, ``drivable`` (drivable, not a lane), ``crosswalk`` or ``off_road`` for a lanelet's types; a
    lanelet typed off-road anywhere is off-road (a sidewalk is never driven on, whatever else it is tagged)."""
    if type_names & set(OFF_ROAD_TYPES):
        return "off_road"
    if type_names & set(CROSSWALK_TYPES):
        return "crosswalk"
    if type_names & set(LANE_TYPES) or not type_names:
        return "lane"
    return "drivable"
