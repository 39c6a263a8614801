"""nuPlan's categories and stop-line types -> the scene format's agent and line types.

Categories are the ``category.name`` values of nuPlan's log DBs (the devkit's tracked object types:
vehicle, pedestrian, bicycle and the static ones); stop-line types are the devkit's ``StopLineType``
values of ``stop_polygons.stop_polygon_type_fid``. The boundary line types are a setting
(``boundary_types`` in the export config), as the devkit does not document them.
"""

from __future__ import annotations

from drivemrp.sim.scene.model import AgentType

# category.name -> type (devkit nuplan/common/actor_state/tracked_objects_types.py: agents are vehicle,
# pedestrian, bicycle; traffic_cone, barrier, czone_sign, generic_object are static objects).
CATEGORY_TYPES = {"vehicle": AgentType.VEHICLE, "pedestrian": AgentType.PEDESTRIAN, "bicycle": AgentType.BICYCLE,
                  "traffic_cone": AgentType.STATIC_OBJECT, "barrier": AgentType.STATIC_OBJECT,
                  "czone_sign": AgentType.STATIC_OBJECT, "generic_object": AgentType.STATIC_OBJECT}
# The devkit's StopLineType (nuplan/common/maps/maps_datatypes.py), by stop_polygon_type_fid.
STOP_LINE_TYPES = {"ped_crossing": 0, "stop_sign": 1, "traffic_light": 2, "turn_stop": 3, "yield": 4, "unknown": 5}
DEFAULT_STOP_LINE_TYPES = ("stop_sign", "traffic_light")
