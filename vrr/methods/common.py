"""What the rendering methods share: input checks, the visible scene, the edge-replicated frame."""

from __future__ import annotations

import numpy as np

from vrr.checks import number as check_number
from vrr.errors import VrrInputError
from vrr.optics.camera import Optics
from vrr.scenes.layers import LayeredScene
from vrr.scenes.scene import Scene


def visible_scene(scene) -> Scene:
    """The RGB-D :class:`~vrr.scenes.scene.Scene` an image method renders (layers flattened)."""
    if isinstance(scene, Scene):
        return scene
    if isinstance(scene, LayeredScene):
        return scene.flatten()
    raise VrrInputError(f"`scene` must be a vrr.Scene or a vrr.LayeredScene; got "
                        f"{type(scene).__name__}")


def check_optics(optics) -> Optics:
    if not isinstance(optics, Optics):
        raise VrrInputError(f"`optics` must be optics (vrr.ThinLens or vrr.EyeOptics); got "
                            f"{type(optics).__name__}")
    return optics


def step_option(step_d, optics: Optics, pitch: float) -> float:
    """The defocus bin width, D: ``step_d`` checked, or the optics' default at this pitch."""
    if step_d is None:
        return optics.default_step_d(pitch)
    return check_number(step_d, "step_d", "diopters (or None)")


def clip_to_input(image: np.ndarray, colour: np.ndarray) -> np.ndarray:
    """Clip (C, H, W) ``image`` to each channel's range in ``colour`` (C, H, W): FFT round-off.

    Every normalised method returns convex combinations of input colours, so the clip removes
    only round-off (and overshoot where a tiny weight divides it).
    """
    low = colour.min(axis=(1, 2), keepdims=True)
    high = colour.max(axis=(1, 2), keepdims=True)
    return np.clip(image, low, high, out=image)


def to_image(planes: np.ndarray) -> np.ndarray:
    """(C, H, W) planes → the (H, W, C) float32 image every method returns."""
    return np.ascontiguousarray(np.moveaxis(planes, 0, -1), dtype=np.float32)
