"""Front-view stick-figure frames of the 53-joint upper body, drawn with PIL (fast, no figures).

The view looks at the person from the front: screen x is world x, screen y is world y (up),
so the person's left hand (``+x``) appears on the viewer's right, as when facing someone.
Left arm and hand are blue, right arm and hand orange, torso and head grey; bones are drawn
back to front (by depth ``z``; the person faces ``+z``). Two insets magnify the hands so
finger poses stay readable. The camera is fixed per clip (fitted to all frames of all
motions shown), so motion is not hidden by re-framing.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from gesturegen.skeleton import UPPER_BODY, Skeleton

__all__ = ["RenderStyle", "render_frames", "palm_coordinates", "LEFT_COLOR", "RIGHT_COLOR"]

Color = tuple[int, int, int]
LEFT_COLOR: Color = (31, 119, 220)
RIGHT_COLOR: Color = (232, 106, 26)
TORSO_COLOR: Color = (70, 70, 70)


@dataclass(frozen=True)
class RenderStyle:
    """Panel size and look. ``width``/``height`` are per panel (side by side doubles width)."""

    width: int = 640
    height: int = 480
    background: Color = (250, 250, 248)
    font_size: int = 14
    hand_insets: bool = True
    body_width: int = 4
    finger_width: int = 1


@lru_cache(maxsize=8)
def _font(size: int) -> ImageFont.ImageFont | ImageFont.FreeTypeFont:
    try:
        return ImageFont.load_default(size=size)
    except TypeError:  # Pillow < 10.1 has only the bitmap font
        return ImageFont.load_default()


def _side_of(skeleton: Skeleton) -> np.ndarray:
    """Per joint: 0 torso/head, 1 left, 2 right."""
    side = np.zeros(skeleton.n_joints, np.int64)
    for j, name in enumerate(skeleton.names):
        side[j] = 1 if name.startswith("left_") else 2 if name.startswith("right_") else 0
    return side


def _fit(points: np.ndarray, box: tuple[float, float, float, float], margin: float = 0.06):
    """Scale and offset mapping world ``(x, y)`` into pixel ``box`` (x0, y0, x1, y1)."""
    pts = points.reshape(-1, points.shape[-1])[:, :2]
    lo, hi = np.percentile(pts, 0.5, axis=0), np.percentile(pts, 99.5, axis=0)
    span = np.maximum(hi - lo, 1e-6)
    x0, y0, x1, y1 = box
    scale = (1 - 2 * margin) * min((x1 - x0) / span[0], (y1 - y0) / span[1])
    centre = 0.5 * (lo + hi)
    return scale, np.array([0.5 * (x0 + x1), 0.5 * (y0 + y1)]), centre


class _Panel:
    """Draws one motion into a region of a canvas; the camera is fitted once per clip."""

    def __init__(self, motions: Sequence[np.ndarray], style: RenderStyle, skeleton: Skeleton):
        self.style = style
        self.skeleton = skeleton
        self.side = _side_of(skeleton)
        self.font = _font(style.font_size)
        self.small = _font(max(style.font_size - 2, 8))
        self._clipped: dict[str, str] = {}
        w, h = style.width, style.height
        self.top = style.font_size + 10
        self.bottom = h - 2 * (style.font_size + 4) - 6
        inset_w = int(0.27 * w) if style.hand_insets else 0
        self.body_box = (4.0, float(self.top), float(w - inset_w - 4), float(self.bottom))
        allpos = np.concatenate([m.reshape(-1, skeleton.n_joints, 3) for m in motions])
        self.scale, self.pix_centre, self.world_centre = _fit(allpos, self.body_box)
        self.bones = [(j, int(p)) for j, p in enumerate(skeleton.parents) if p >= 0]
        self.finger = np.array(
            [
                "_hand_" in n or any(f in n for f in ("thumb", "index", "middle", "ring", "pinky"))
                for n in skeleton.names
            ]
        )
        self.insets = []
        if style.hand_insets:
            size = min(inset_w - 8, (self.bottom - self.top) // 2 - 8)
            x0 = w - inset_w + (inset_w - size) // 2
            for k, side in enumerate(("left", "right")):
                frame_joints = [
                    skeleton.index(f"{side}_{n}")
                    for n in ("wrist", "middle_1", "index_1", "pinky_1")
                ]
                part = skeleton.parts[f"{side}_hand"]
                joints = [frame_joints[0], *range(part.start, part.stop)]
                flat = palm_coordinates(allpos, joints, frame_joints, side)  # (N, K, 2)
                lo, hi = np.percentile(flat, 0.5, axis=(0, 1)), np.percentile(flat, 99.5, (0, 1))
                scale = 0.84 * size / max(float((hi - lo).max()), 1e-4)
                y0 = self.top + 4 + k * (size + 12)
                box = (x0, y0, x0 + size, y0 + size)
                self.insets.append((side, joints, frame_joints, box, scale, 0.5 * (lo + hi)))

    def _to_px(self, xy: np.ndarray) -> np.ndarray:
        out = (xy - self.world_centre) * self.scale
        return np.stack([self.pix_centre[0] + out[..., 0], self.pix_centre[1] - out[..., 1]], -1)

    def draw(
        self,
        draw: ImageDraw.ImageDraw,
        pose: np.ndarray,
        dx: int,
        title: str,
        caption: str,
        time_s: float | None,
    ) -> None:
        st = self.style
        px = self._to_px(pose[:, :2]) + np.array([dx, 0])
        colors = (TORSO_COLOR, LEFT_COLOR, RIGHT_COLOR)
        depth = pose[:, 2]
        order = sorted(self.bones, key=lambda b: depth[b[0]] + depth[b[1]])
        for j, p in order:
            width = st.finger_width if self.finger[j] else st.body_width
            draw.line([tuple(px[p]), tuple(px[j])], fill=colors[self.side[j]], width=width)
        self._head(draw, px, pose)
        for j in range(len(px)):
            r = 1.5 if self.finger[j] else 3.5
            x, y = px[j]
            draw.ellipse([x - r, y - r, x + r, y + r], fill=colors[self.side[j]])
        for inset in self.insets:
            self._inset(draw, pose, inset, dx)
        if title:
            draw.text((dx + 6, 4), title, fill=(20, 20, 20), font=self.font)
        if time_s is not None:
            label = f"{time_s:6.2f} s"
            tw = draw.textlength(label, font=self.small)
            draw.text((dx + st.width - tw - 6, 6), label, fill=(90, 90, 90), font=self.small)
        if caption:
            y = self.bottom + 4
            for line in caption.split("\n")[:2]:
                draw.text((dx + 6, y), self._clip(line), fill=(20, 20, 20), font=self.font)
                y += st.font_size + 4

    def _clip(self, text: str) -> str:
        """``text`` shortened with "..." to fit the panel width (cached per string)."""
        if text not in self._clipped:
            width = self.style.width - 12
            out = text
            if self.font.getlength(out) > width:
                while out and self.font.getlength(out + "...") > width:
                    out = out[:-1]
                out += "..."
            self._clipped[text] = out
        return self._clipped[text]

    def _head(self, draw: ImageDraw.ImageDraw, px: np.ndarray, pose: np.ndarray) -> None:
        names = self.skeleton.names
        if "nose" not in names or "head_top" not in names:
            return
        nose, top = names.index("nose"), names.index("head_top")
        centre = 0.5 * (px[nose] + px[top])
        r = max(0.5 * float(np.linalg.norm(pose[nose] - pose[top])) * self.scale, 5.0)
        draw.ellipse(
            [centre[0] - r, centre[1] - r, centre[0] + r, centre[1] + r],
            outline=TORSO_COLOR,
            width=2,
        )

    def _inset(self, draw: ImageDraw.ImageDraw, pose: np.ndarray, inset: tuple, dx: int) -> None:
        side, joints, frame_joints, (x0, y0, x1, y1), scale, centre = inset
        color = LEFT_COLOR if side == "left" else RIGHT_COLOR
        draw.rectangle([x0 + dx, y0, x1 + dx, y1], outline=(200, 200, 200), width=1)
        draw.text((x0 + dx + 4, y0 + 2), f"{side} hand (palm)", fill=color, font=self.small)
        flat = palm_coordinates(pose[None], joints, frame_joints, side)[0] - centre
        cx, cy = dx + 0.5 * (x0 + x1), 0.5 * (y0 + y1) + 0.04 * (y1 - y0)
        pts = np.stack([cx + flat[:, 0] * scale, cy - flat[:, 1] * scale], -1)
        index = {j: k for k, j in enumerate(joints)}
        for j in joints[1:]:
            p = int(self.skeleton.parents[j])
            if p in index:
                draw.line([tuple(pts[index[p]]), tuple(pts[index[j]])], fill=color, width=2)
        for x, y in pts:
            draw.ellipse([x - 2, y - 2, x + 2, y + 2], fill=color)


def palm_coordinates(
    positions: np.ndarray, joints: Sequence[int], frame_joints: Sequence[int], side: str
) -> np.ndarray:
    """Hand joints ``(N, K, 2)`` in the palm plane, fingers pointing up, from ``(N, J, 3)``.

    The palm frame: origin at the wrist, ``y`` from the wrist to the middle-finger base, ``x``
    across the knuckles (pinky to index; mirrored for the right hand so both thumbs point
    inwards), dropping the palm normal. Finger spread stays visible at any wrist turn; curl
    shows as foreshortening.

    Args:
        joints: the ``K`` joints to project; frame_joints: wrist, middle_1, index_1, pinky_1.
    """
    wrist, middle, index, pinky = (positions[:, j] for j in frame_joints)
    y = middle - wrist
    y /= np.maximum(np.linalg.norm(y, axis=-1, keepdims=True), 1e-9)
    x = index - pinky
    x -= (x * y).sum(-1, keepdims=True) * y
    x /= np.maximum(np.linalg.norm(x, axis=-1, keepdims=True), 1e-9)
    if side == "right":
        x = -x
    rel = positions[:, list(joints)] - wrist[:, None]
    return np.stack([(rel * x[:, None]).sum(-1), (rel * y[:, None]).sum(-1)], -1)


def _check_positions(positions: np.ndarray, skeleton: Skeleton, what: str) -> np.ndarray:
    positions = np.asarray(positions, np.float64)
    if positions.ndim != 3 or positions.shape[1:] != (skeleton.n_joints, 3):
        raise ValueError(f"{what} must be (T, {skeleton.n_joints}, 3), got {positions.shape}")
    return positions


def render_frames(
    positions: np.ndarray,
    fps: float = 15.0,
    captions: Sequence[str] | None = None,
    title: str = "",
    compare: np.ndarray | None = None,
    compare_captions: Sequence[str] | None = None,
    compare_title: str = "",
    style: RenderStyle | None = None,
    skeleton: Skeleton = UPPER_BODY,
    camera_poses: np.ndarray | None = None,
) -> Iterator[np.ndarray]:
    """Yield RGB frames ``(H, W, 3)`` uint8 of a motion, optionally beside a second one.

    Args:
        positions: ``(T, J, 3)`` joint positions, y up, person facing ``+z``.
        fps: frame rate (for the time stamp).
        captions: ``T`` strings (up to two lines each, e.g. word and labels), or ``None``.
        title: panel title.
        compare: ``(T2, J, 3)`` second motion drawn to the right with the same camera; the
            shorter motion holds its last frame.
        compare_captions, compare_title: captions and title of the second panel.
        style: panel size and look (default 640x480 per panel).
        camera_poses: ``(R, J, 3)`` poses the camera (body view and hand insets) is fitted to
            instead of the drawn motions, so several videos share one camera exactly (the
            stimuli of a study); default: fitted to the drawn motions.

    Yields:
        ``(H, W, 3)`` frames; ``W`` is twice the panel width with ``compare``.
    """
    style = style or RenderStyle()
    positions = _check_positions(positions, skeleton, "positions")
    motions = [positions]
    if compare is not None:
        motions.append(_check_positions(compare, skeleton, "compare"))
    fitted = (
        motions
        if camera_poses is None
        else [_check_positions(camera_poses, skeleton, "camera_poses")]
    )
    panel = _Panel(fitted, style, skeleton)
    n = max(len(m) for m in motions)
    all_captions = [captions, compare_captions]
    titles = [title, compare_title]
    size = (style.width * len(motions), style.height)
    for t in range(n):
        img = Image.new("RGB", size, style.background)
        draw = ImageDraw.Draw(img)
        for k, motion in enumerate(motions):
            caps = all_captions[k]
            cap = caps[min(t, len(caps) - 1)] if caps else ""
            panel.draw(
                draw, motion[min(t, len(motion) - 1)], k * style.width, titles[k], cap, t / fps
            )
        if len(motions) > 1:
            draw.line([(style.width, 0), (style.width, style.height)], fill=(180, 180, 180))
        yield np.asarray(img)
