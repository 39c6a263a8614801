import numpy as np

from drivemrp.render.scene_preview import render_scene_preview


def test_preview_draws_road_agents_and_the_ego(one_scene):
    scene, meta = one_scene
    image = render_scene_preview(scene, meta, size_px=400, metres_per_pixel=0.2, forward_offset_m=0.0)
    assert image.shape == (400, 400, 3) and image.dtype == np.uint8
    # The ego (green) sits at the centre; the drivable area (grey) covers a good part of the image.
    centre = image[195:205, 195:205].reshape(-1, 3)
    assert ((centre[:, 1] > 180) & (centre[:, 0] < 120)).any()
    grey = (np.abs(image.astype(int) - 78).max(-1) <= 2).mean()
    assert grey > 0.05
    again = render_scene_preview(scene, meta, size_px=400, metres_per_pixel=0.2, forward_offset_m=0.0)
    assert np.array_equal(image, again)


def test_preview_refuses_a_batch(procedural_scenes):
    import pytest

    from drivemrp.sim.scene.model import stack_scenes

    with pytest.raises(ValueError, match="one scene"):
        render_scene_preview(stack_scenes([s for s, _ in procedural_scenes[:2]]))
