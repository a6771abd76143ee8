import numpy as np
import pytest

from narrated.sim import COLORS, TabletopScene, asset, catalogue, lookup


def test_catalogue_has_enough_kinds_and_a_split():
    objects, containers = catalogue("object"), catalogue("container")
    assert len(objects) >= 8 and len(containers) >= 3
    for kind in ("object", "container"):
        assert catalogue(kind, "seen") and catalogue(kind, "unseen")
    names = [a.name for a in catalogue()]
    assert len(names) == len(set(names))


def test_lookup_matches_names_synonyms_and_colours():
    assert lookup("the small red rubber duck").name == "duck"
    assert lookup("coca cola can").name == "can"
    assert lookup("blue container").name == "box"
    assert lookup("spaceship") is None
    with pytest.raises(KeyError, match="no asset called"):
        asset("spaceship")


def test_scene_builds_renders_and_boxes_objects(scene):
    duck = scene.add_object("duck", (0.0, 0.08), color="yellow")
    box = scene.add_object("box", (0.0, -0.06), color="red")
    scene.settle()
    view = scene.render()
    assert view.rgb.shape == (64, 64, 3) and view.rgb.dtype == np.uint8
    assert set(view.boxes) == {duck, box}
    assert view.labels[box] == "red box"
    x1, y1, x2, y2 = view.boxes[duck]
    assert 0 <= x1 < x2 <= 64 and 0 <= y1 < y2 <= 64
    # The duck is at +y, which the camera sees on its right.
    assert (x1 + x2) / 2 > (view.boxes[box][0] + view.boxes[box][2]) / 2


def test_every_asset_rests_on_the_table(scene):
    for spec in catalogue():
        handle = scene.add_object(spec.name, (0.0, 0.0))
        scene.settle()
        low, high = scene._p.getAABB(handle, physicsClientId=scene.client)
        assert -0.015 < low[2] < 0.01, spec.name  # mesh hulls may sink a few mm
        assert 0.005 < high[2] - low[2] < 0.1, spec.name
        scene.remove(handle)


def test_unknown_colour_is_an_error(scene):
    with pytest.raises(ValueError, match="unknown colour"):
        scene.add_object("duck", (0, 0), color="mauve")
    assert "red" in COLORS


def test_two_scenes_live_in_one_process():
    with TabletopScene(image_size=(32, 32), with_robot=False) as a, TabletopScene(image_size=(32, 32)) as b:
        a.add_object("cube", (0.0, 0.0))
        assert a.client != b.client
        assert len(a.objects) == 1 and len(b.objects) == 0
        assert a.render().boxes and not b.render().boxes


def test_camera_round_trip_world_pixel_table(scene):
    point = np.array([0.05, -0.1, 0.0])
    pixel = scene.camera.world_to_pixel(point)
    assert np.allclose(scene.camera.pixel_to_table(pixel), point, atol=1e-6)


def test_robot_carries_and_releases_an_object():
    with TabletopScene(image_size=(32, 32)) as world:
        cube = world.add_object("cube", (0.0, 0.0))
        world.settle()
        world.move_gripper(world.centre(cube))
        world.grasp(cube)
        world.move_gripper((0.05, 0.1, 0.15))
        assert np.allclose(world.centre(cube)[:2], (0.05, 0.1), atol=0.01)
        world.release()
        world.settle()
        assert world.centre(cube)[2] < 0.03
        assert np.allclose(world.centre(cube)[:2], (0.05, 0.1), atol=0.02)


def test_the_kinematic_arm_stays_where_it_was_put_while_physics_runs():
    with TabletopScene(image_size=(32, 32)) as world:
        world.move_gripper((0.0, 0.05, 0.2))
        before = world.gripper_position()
        world.step(240)
        assert np.allclose(world.gripper_position(), before, atol=1e-6)
