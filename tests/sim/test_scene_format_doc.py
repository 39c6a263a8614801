"""The format document must describe every field the code reads and writes."""

from drivemrp.sim.scene.model import SUBSTRUCTS, Scene
from tests.conftest import REPO_ROOT


def test_every_scene_field_is_documented():
    text = (REPO_ROOT / "docs" / "scene-format.md").read_text()
    names = [f"{sub}.{field}" for sub, cls in SUBSTRUCTS.items() for field in cls.FIELD_SPECS]
    names += list(Scene.FIELD_SPECS)
    missing = [name for name in names if f"`{name}`" not in text]
    assert not missing, missing


def test_the_documented_header_carries_the_current_schema_version():
    from drivemrp.sim.scene.files import SCENE_SCHEMA_VERSION

    text = (REPO_ROOT / "docs" / "scene-format.md").read_text()
    assert f'"schema_version": {SCENE_SCHEMA_VERSION},' in text
    assert f"# Scene files (schema version {SCENE_SCHEMA_VERSION})" in text
