"""Argoverse 2 sensor / scenario-mining logs (feather files + map JSON) -> scene files."""
