"""The PyBullet tabletop world: scene, asset catalogue, camera, ground-truth relations, scripted teacher."""

from narrated.sim.assets import COLORS, AssetSpec, asset, catalogue, lookup
from narrated.sim.camera import Camera
from narrated.sim.scene import SceneObject, TabletopScene, View

__all__ = ["COLORS", "AssetSpec", "Camera", "SceneObject", "TabletopScene", "View", "asset", "catalogue", "lookup"]
