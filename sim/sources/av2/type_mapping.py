"""Argoverse 2's categories and lane marks -> the scene format's agent and line types.

Sensor-dataset cuboid categories (av2-api ``AnnotationCategories``), motion-forecasting object
types (av2-api ``ObjectType``) and lane marks (av2-api ``LaneMarkType``): SOLID_* -> solid,
DASHED_* and DOUBLE_DASH_* -> dashed, DOUBLE_SOLID_* -> double solid, SOLID_DASH_* / DASH_SOLID_*
-> solid (the conservative reading: one side may not cross), NONE / UNKNOWN -> virtual.
"""

from __future__ import annotations

from drivemrp.sim.scene.model import AgentType, LineType

VEHICLES = ("REGULAR_VEHICLE", "LARGE_VEHICLE", "BUS", "BOX_TRUCK", "TRUCK", "TRUCK_CAB", "VEHICULAR_TRAILER",
            "SCHOOL_BUS", "ARTICULATED_BUS", "RAILED_VEHICLE", "MESSAGE_BOARD_TRAILER", "TRAFFIC_LIGHT_TRAILER")
PEDESTRIANS = ("PEDESTRIAN", "STROLLER", "WHEELCHAIR", "OFFICIAL_SIGNALER", "DOG")
TWO_WHEELERS = ("BICYCLE", "BICYCLIST", "MOTORCYCLE", "MOTORCYCLIST", "WHEELED_DEVICE", "WHEELED_RIDER")
CATEGORY_TYPES = {**{c: AgentType.VEHICLE for c in VEHICLES}, **{c: AgentType.PEDESTRIAN for c in PEDESTRIANS},
                  **{c: AgentType.BICYCLE for c in TWO_WHEELERS}}  # everything else (cones, bollards...): static

OBJECT_TYPES = {"vehicle": AgentType.VEHICLE, "bus": AgentType.VEHICLE, "pedestrian": AgentType.PEDESTRIAN,
                "cyclist": AgentType.BICYCLE, "motorcyclist": AgentType.BICYCLE}  # the rest: static objects


def lane_mark_type(mark: str) -> LineType:
    mark = (mark or "NONE").upper()
    if mark.startswith("DOUBLE_SOLID"):
        return LineType.DOUBLE_SOLID
    if mark.startswith(("DASHED", "DOUBLE_DASH")):  # av2-api spells DOUBLE_DASH_WHITE / DOUBLE_DASH_YELLOW
        return LineType.DASHED
    if mark.startswith(("SOLID", "DASH_SOLID")):
        return LineType.SOLID
    return LineType.VIRTUAL


def category_agent_type(category: str) -> AgentType:
    """A sensor-dataset cuboid category -> agent type; anything not moving on its own (cones, bollards,
    signs...) is a static object."""
    return CATEGORY_TYPES.get(str(category), AgentType.STATIC_OBJECT)


def object_agent_type(object_type: str) -> AgentType:
    """A motion-forecasting object type -> agent type; static, background, construction and unknown are
    static objects."""
    return OBJECT_TYPES.get(str(object_type), AgentType.STATIC_OBJECT)
