"""CommonRoad scenarios (XML, read with commonroad-io) as a scene source."""
