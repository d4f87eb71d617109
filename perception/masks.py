"""Object masks on the reference frame from one prompt per object.

A prompt is a box ``[x0, y0, x1, y1]`` or a click ``[x, y]`` in left-image pixels, given on
the command line (``NAME=box:x0,y0,x1,y1`` or ``NAME=click:x,y``) or as a JSON file::

    {"frame": 0, "objects": {"mug": {"box": [210, 150, 330, 260]}, "plate": {"click": [400, 300]}}}

The mask backend (``MaskBackend``: ``mask(image, depth, above_table, prompt) -> (H, W) bool``)
is chosen by ``masks.backend``. The default, ``grabcut``, seeds OpenCV's GrabCut with the
prompt's box (a click seeds a ``click_box_px`` box and a sure-foreground pixel), marks the
table-plane pixels inside it as probable background, then cuts the result at depth jumps of
more than ``depth_edge_m`` and keeps the connected piece under the prompt.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import cv2
import numpy as np
from numpy.typing import NDArray

from demobridge_env.errors import ResourceLimitError
from demobridge_env.json_safe import read_json_file
from demobridge_env.limits import limit_hint, limits
from demobridge_env.scene.fields import MAX_NAME_CHARS, NAME_PATTERN
from demobridge_env.yaml_safe import cap_problems, shorten, shorten_text
from perception.config import MaskConfig
from perception.errors import PromptError, SegmentationError


@dataclass(frozen=True)
class Prompt:
    name: str
    box: tuple[int, int, int, int] | None = None  # x0, y0, x1, y1 (px, inclusive)
    click: tuple[int, int] | None = None  # x, y (px)

    def seed_box(self, click_box_px: int) -> tuple[int, int, int, int]:
        if self.box is not None:
            return self.box
        if self.click is None:
            raise PromptError(f"prompt {self.name!r} has neither a box nor a click")
        x, y, h = self.click[0], self.click[1], click_box_px // 2
        return (x - h, y - h, x + h, y + h)

    def centre(self) -> tuple[int, int]:
        if self.click is not None:
            return self.click
        x0, y0, x1, y1 = self.seed_box(0)
        return ((x0 + x1) // 2, (y0 + y1) // 2)


def _ints(values: object, n: int, where: str) -> tuple[int, ...]:
    if not (
        isinstance(values, list | tuple)
        and len(values) == n
        and all(isinstance(v, int | float) and not isinstance(v, bool) for v in values)
    ):
        raise PromptError(f"{where}: expected {n} numbers, got {shorten(values)}")
    if not all(isinstance(v, int) or math.isfinite(v) for v in values):
        raise PromptError(f"{where}: expected {n} finite numbers (pixels), got {shorten(values)}")
    return tuple(round(v) for v in values)


def _prompt(name: str, raw: object, where: str) -> Prompt:
    if not isinstance(name, str) or not NAME_PATTERN.fullmatch(name):
        raise PromptError(
            f"{where}: object names are letters, digits, _ . or -, got {shorten(name)}"
        )
    if len(name) > MAX_NAME_CHARS:
        raise PromptError(
            f"{where}: object names are at most {MAX_NAME_CHARS} characters, got {len(name):,}"
        )
    if not isinstance(raw, dict) or len(raw) != 1 or next(iter(raw)) not in ("box", "click"):
        raise PromptError(f"{where}: give exactly one of box: [x0, y0, x1, y1] or click: [x, y]")
    if "box" in raw:
        x0, y0, x1, y1 = _ints(raw["box"], 4, f"{where}.box")
        if x1 <= x0 or y1 <= y0:
            raise PromptError(f"{where}.box: needs x0 < x1 and y0 < y1, got {[x0, y0, x1, y1]}")
        return Prompt(name, box=(x0, y0, x1, y1))
    x, y = _ints(raw["click"], 2, f"{where}.click")
    return Prompt(name, click=(x, y))


def load_prompts(path: str | Path) -> tuple[int, list[Prompt]]:
    """The reference frame and the prompts of a prompt JSON file."""
    path = Path(path)
    try:  # within max_json_file_bytes, max_nesting_depth and max_json_values
        data = read_json_file(path, "prompt file")
    except (OSError, ValueError) as exc:  # UnicodeDecodeError and JSONDecodeError among them
        raise PromptError(f"{path}: not a readable JSON prompt file ({exc})") from None
    if not isinstance(data, dict) or not isinstance(data.get("objects"), dict):
        raise PromptError(f'{path}: expected {{"frame": 0, "objects": {{NAME: {{"box": ...}}}}}}')
    frame = data.get("frame", 0)
    if not isinstance(frame, int) or isinstance(frame, bool) or frame < 0:
        raise PromptError(f"{path}: frame must be an integer >= 0, got {frame!r}")
    if len(data["objects"]) > limits().max_objects:
        raise ResourceLimitError(
            f"{path}: {len(data['objects']):,} objects prompted, over the limit of "
            f"{limits().max_objects:,} ({limit_hint('max_objects')})"
        )
    objects = data["objects"].items()
    prompts = [_prompt(n, raw, f"{path}: objects.{shorten_text(n)}") for n, raw in objects]
    if not prompts:
        raise PromptError(f"{path}: no objects prompted")
    return frame, prompts


def parse_prompt_arg(text: str) -> Prompt:
    """``NAME=box:x0,y0,x1,y1`` or ``NAME=click:x,y``."""
    name, _, rest = text.partition("=")
    kind, _, numbers = rest.partition(":")
    where = f"--prompt {shorten(text)}"
    try:
        values = [float(v) for v in numbers.split(",")]
    except ValueError:
        raise PromptError(f"{where}: numbers expected after {shorten_text(kind)}:") from None
    return _prompt(name, {kind: values}, where)


def check_prompts(prompts: Sequence[Prompt], size: tuple[int, int]) -> None:
    """Every prompt lies inside a ``size = (width, height)`` image; names are unique."""
    w, h = size
    problems = []
    for p in prompts:
        pts = [p.click] if p.click is not None else [p.box[:2], p.box[2:]] if p.box else []
        for x, y in pts:
            if not (0 <= x < w and 0 <= y < h):
                point = f"({shorten(x)}, {shorten(y)})"
                problems.append(f"{p.name}: {point} is outside the {w}x{h} px image")
    names = [p.name for p in prompts]
    dupes = sorted({n for n in names if names.count(n) > 1})
    if dupes:
        problems.append(f"objects prompted twice: {', '.join(dupes)}")
    if problems:
        raise PromptError("bad prompt: " + "; ".join(cap_problems(problems)))


class MaskBackend(Protocol):
    def mask(
        self,
        image: NDArray[np.uint8],
        depth: NDArray[np.float32],
        above_table: NDArray[np.bool_],
        prompt: Prompt,
    ) -> NDArray[np.bool_]: ...


def depth_edges(depth: NDArray[np.float32], jump_m: float) -> NDArray[np.bool_]:
    """Pixels next to a depth jump larger than ``jump_m`` (or next to missing depth)."""
    d = np.nan_to_num(depth, nan=1e3)
    edges = np.zeros(depth.shape, bool)
    dx = np.abs(np.diff(d, axis=1)) > jump_m
    dy = np.abs(np.diff(d, axis=0)) > jump_m
    edges[:, 1:] |= dx
    edges[:, :-1] |= dx
    edges[1:, :] |= dy
    edges[:-1, :] |= dy
    return edges


class GrabCutBackend:
    def __init__(self, config: MaskConfig) -> None:
        self.config = config

    def mask(
        self,
        image: NDArray[np.uint8],
        depth: NDArray[np.float32],
        above_table: NDArray[np.bool_],
        prompt: Prompt,
    ) -> NDArray[np.bool_]:
        h, w = image.shape[:2]
        x0, y0, x1, y1 = prompt.seed_box(self.config.click_box_px)
        x0, y0, x1, y1 = max(x0, 0), max(y0, 0), min(x1, w - 1), min(y1, h - 1)
        seed = np.full((h, w), cv2.GC_BGD, np.uint8)
        seed[y0 : y1 + 1, x0 : x1 + 1] = cv2.GC_PR_FGD
        inside = np.zeros((h, w), bool)
        inside[y0 : y1 + 1, x0 : x1 + 1] = True
        seed[inside & ~above_table & np.isfinite(depth)] = cv2.GC_PR_BGD
        if prompt.click is not None:
            seed[prompt.click[1], prompt.click[0]] = cv2.GC_FGD
        bgd, fgd = np.zeros((1, 65)), np.zeros((1, 65))
        bgr = np.ascontiguousarray(image[:, :, ::-1])
        fg = (seed == cv2.GC_FGD) | (seed == cv2.GC_PR_FGD)
        if not fg.any() or fg.all():
            raise SegmentationError(
                f"the mask of {prompt.name!r} came out empty: nothing inside its prompt stands "
                "above the table; check its prompt"
            )
        no_rect = (0, 0, 0, 0)
        cv2.grabCut(bgr, seed, no_rect, bgd, fgd, self.config.iterations, cv2.GC_INIT_WITH_MASK)
        mask = (seed == cv2.GC_FGD) | (seed == cv2.GC_PR_FGD)
        mask &= ~depth_edges(depth, self.config.depth_edge_m) & above_table
        return _piece_under(mask, prompt, inside, self.config.min_pixels)


def _piece_under(
    mask: NDArray[np.bool_], prompt: Prompt, inside: NDArray[np.bool_], min_pixels: int
) -> NDArray[np.bool_]:
    """The connected piece under the click, or the largest piece in the box."""
    count, labels = cv2.connectedComponents(mask.astype(np.uint8), connectivity=8)
    if count <= 1:
        raise SegmentationError(f"the mask of {prompt.name!r} came out empty; check its prompt")
    cx, cy = prompt.centre()
    label = int(labels[cy, cx]) if prompt.click is not None else 0
    if label == 0:
        sizes = np.bincount(labels[inside & mask].ravel(), minlength=count)
        sizes[0] = 0
        label = int(np.argmax(sizes))
    piece = labels == label
    if piece.sum() < min_pixels:
        raise SegmentationError(
            f"the mask of {prompt.name!r} has {int(piece.sum())} pixels (fewer than "
            f"masks.min_pixels = {min_pixels}); check its prompt"
        )
    piece = cv2.morphologyEx(piece.astype(np.uint8), cv2.MORPH_CLOSE, np.ones((5, 5), np.uint8))
    return piece.astype(bool)


MASK_BACKENDS: dict[str, Callable[[MaskConfig], MaskBackend]] = {"grabcut": GrabCutBackend}


def make_mask_backend(config: MaskConfig) -> MaskBackend:
    if config.backend not in MASK_BACKENDS:
        raise SegmentationError(
            f"unknown mask backend {config.backend!r}; valid: {', '.join(MASK_BACKENDS)}"
        )
    return MASK_BACKENDS[config.backend](config)
