"""nuPlan on disk (log DBs, GeoPackage maps, the front camera) -> scene files, without the devkit."""
