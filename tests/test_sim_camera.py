"""The camera: projection agrees with rendering, blocks are big enough, matrices agree with pybullet."""
import numpy as np
import pybullet as p
import pytest

from ttlib.sim.camera import Camera
from ttlib.sim.scene import BLOCK_REGION, make_scene
from ttlib.sim.world import World

(X0, X1), (Y0, Y1) = BLOCK_REGION


def corner_scene(shapes):
    colours = ("red", "blue", "green", "yellow")
    xys = ((X0, Y0), (X0, Y1), (X1, Y0), (X1, Y1))
    return make_scene([(c, s, xy, 0.4) for c, s, xy in zip(colours, shapes, xys)])


@pytest.fixture(scope="module")
def world():
    w = World()
    yield w
    w.close()


def test_matrices_match_pybullet():
    cam = Camera()
    view = np.array(p.computeViewMatrix(cam.eye, cam.target, [0, 0, 1])).reshape(4, 4).T
    proj = np.array(p.computeProjectionMatrixFOV(cam.fov_y, cam.width / cam.height, cam.near,
                                                 cam.far)).reshape(4, 4).T
    np.testing.assert_allclose(cam.view, view, atol=1e-6)
    np.testing.assert_allclose(cam.projection, proj, atol=1e-6)


def test_intrinsics_and_extrinsics_give_project():
    cam = Camera()
    pt = np.array([0.55, 0.07, 0.03])
    c = cam.extrinsics @ np.r_[pt, 1.0]
    assert c[2] > 0                                   # in front of the camera (OpenCV z forward)
    uv = cam.intrinsics @ c[:3]
    np.testing.assert_allclose(cam.project(pt), uv[:2] / uv[2])
    assert cam.project(np.stack([pt, pt])).shape == (2, 2)
    assert cam.to_dict()["image_hw"] == [64, 96]
    assert Camera.from_dict(cam.to_dict()) == cam


@pytest.mark.parametrize("shapes", [("cube", "cylinder", "cylinder", "cube"),
                                    ("cylinder", "cube", "cube", "cylinder")])
def test_block_centroids_match_projection_and_blocks_span_8px(world, shapes):
    """The worst case: blocks in the four corners of the workspace (the far ones are smallest)."""
    sc = corner_scene(shapes)
    world.reset(sc)
    _, seg = world.render_segmentation()
    for i, body in enumerate(world.block_ids):
        ys, xs = np.nonzero(seg == body)
        assert xs.max() - xs.min() + 1 >= 8 and ys.max() - ys.min() + 1 >= 8, sc.blocks[i]
        px = world.camera.project(sc.blocks[i].position)
        assert abs(xs.mean() - px[0]) < 0.75 and abs(ys.mean() - px[1]) < 0.75, (sc.blocks[i], px)
        assert seg[int(round(px[1])), int(round(px[0]))] == body


def test_flat_markers_land_where_projected(world):
    """Thin tiles (no visible sides to bias the centroid): sub-pixel agreement, at 2 sizes."""
    for hw in ((64, 96), (192, 288)):
        w = World(image_hw=hw)
        w.reset(corner_scene(("cube",) * 4))
        for b in w.block_ids + [w.robot.body]:
            p.removeBody(b, physicsClientId=w.client)
        tiles = []
        for x in (0.42, 0.52, 0.62):
            for y in (-0.14, 0.0, 0.12):
                vis = p.createVisualShape(p.GEOM_BOX, halfExtents=[0.01, 0.01, 0.0005],
                                          rgbaColor=[1, 0, 0, 1], physicsClientId=w.client)
                tiles.append((p.createMultiBody(0, -1, vis, [x, y, 0.03], physicsClientId=w.client),
                              (x, y, 0.03)))
        _, seg = w.render_segmentation()
        for body, pt in tiles:
            ys, xs = np.nonzero(seg == body)
            px = w.camera.project(pt)
            assert abs(xs.mean() - px[0]) < 0.6 and abs(ys.mean() - px[1]) < 0.6, (hw, pt, px)
        w.close()


def test_image_directions():
    cam = Camera()
    axes = cam.table_axes()
    o = np.array([0.52, 0.0, 0.025])
    assert cam.project(o + 0.1 * axes["right"])[0] > cam.project(o)[0] + 10
    assert cam.project(o + 0.1 * axes["front"])[1] > cam.project(o)[1] + 10
    assert cam.depth_of(o + 0.1 * axes["front"]) < cam.depth_of(o)


def test_two_worlds_live_in_one_process():
    a, b = World(), World()
    try:
        assert a.client != b.client
        a.reset(corner_scene(("cube",) * 4))
        b.reset(corner_scene(("cylinder",) * 4))
        assert a.render().shape == b.render().shape == (64, 96, 3)
        assert not np.array_equal(a.render(), b.render())
    finally:
        a.close()
        b.close()


def test_rendering_is_cheap(world):
    world.reset(corner_scene(("cube", "cylinder", "cube", "cylinder")))
    world.render_seconds, world.frames_rendered = 0.0, 0
    for _ in range(20):
        world.render()
    ms = 1000 * world.render_seconds / world.frames_rendered
    assert ms < 15, f"{ms:.1f} ms per frame (the full Panda meshes would cost ~20)"
