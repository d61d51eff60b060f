"""Images for the reports: the PFM reader, the tone map raylab's PNG writer uses, error maps in
false colour, and the compressed thumbnails the HTML report inlines.

No matplotlib here (it is slow to import): colour maps come as small lookup tables, and
encoding uses Pillow (Debian's python3-pil, which python3-matplotlib depends on).
"""

from __future__ import annotations

import base64
import io

import numpy as np


class ImageError(ValueError):
    pass


def read_pfm(path: str) -> np.ndarray:
    """A PFM file as a float32 array (height, width, 3), row 0 the top of the image."""
    with open(path, "rb") as f:
        data = f.read()
    parts: list[bytes] = []
    pos = 0
    while len(parts) < 4:  # magic, width, height, scale: whitespace-separated tokens
        while pos < len(data) and data[pos:pos + 1].isspace():
            pos += 1
        start = pos
        while pos < len(data) and not data[pos:pos + 1].isspace():
            pos += 1
        if start == pos:
            raise ImageError(f"{path}: truncated PFM header")
        parts.append(data[start:pos])
    pos += 1  # exactly one whitespace byte ends the header
    magic = parts[0]
    if magic not in (b"PF", b"Pf"):
        raise ImageError(f"{path}: not a PFM file (magic {magic!r})")
    try:
        width, height, scale = int(parts[1]), int(parts[2]), float(parts[3])
    except ValueError:
        raise ImageError(f"{path}: bad PFM header") from None
    channels = 3 if magic == b"PF" else 1
    dtype = "<f4" if scale < 0 else ">f4"
    count = width * height * channels
    if len(data) - pos < count * 4:
        raise ImageError(f"{path}: {width}x{height} PFM has too little data")
    img = np.frombuffer(data, dtype=dtype, count=count, offset=pos).astype(np.float32)
    img = img.reshape(height, width, channels)[::-1]  # PFM stores the bottom row first
    if channels == 1:
        img = np.repeat(img, 3, axis=2)
    return np.ascontiguousarray(img)


def srgb_encode(linear: np.ndarray) -> np.ndarray:
    x = np.clip(np.nan_to_num(linear, nan=0.0, posinf=1.0, neginf=0.0), 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)


def to_8bit(display: np.ndarray) -> np.ndarray:
    """Display values in [0, 1] (HxWx3) as uint8."""
    return (np.clip(display, 0.0, 1.0) * 255 + 0.5).astype(np.uint8)


def tone_map(linear: np.ndarray) -> np.ndarray:
    """As raylab writes PNGs: clamp to [0, 1], sRGB-encode; uint8 HxWx3."""
    return to_8bit(srgb_encode(linear))


def abs_error(test: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """|test - reference|, linear radiance, mean of R, G, B (HxW); NaN and inf count as 0."""
    diff = np.abs(test.astype(np.float64) - ref.astype(np.float64)).mean(axis=2)
    return np.nan_to_num(diff, nan=0.0, posinf=0.0, neginf=0.0)


# Inferno at 9 stops (matplotlib's values), interpolated: the absolute-error map's colours.
_INFERNO = np.array([[0.001, 0.000, 0.014], [0.122, 0.047, 0.282], [0.341, 0.062, 0.429],
                     [0.550, 0.161, 0.506], [0.736, 0.216, 0.330], [0.881, 0.393, 0.209],
                     [0.978, 0.557, 0.035], [0.976, 0.789, 0.189], [0.988, 0.998, 0.645]])


def false_colour(values: np.ndarray, vmax: float) -> np.ndarray:
    """HxW values in [0, vmax] as inferno colours, uint8 HxWx3 (linear scale)."""
    t = np.clip(values / (vmax or 1e-12), 0.0, 1.0) * (len(_INFERNO) - 1)
    lo = np.floor(t).astype(int)
    hi = np.minimum(lo + 1, len(_INFERNO) - 1)
    f = (t - lo)[..., None]
    return to_8bit(_INFERNO[lo] * (1 - f) + _INFERNO[hi] * f)


def gradient_css(name: str = "inferno") -> str:
    """A CSS linear-gradient of a colour map, for legends drawn without an image."""
    stops = _INFERNO if name == "inferno" else _MAGMA
    return "linear-gradient(to right, " + ", ".join(
        f"rgb({int(r * 255)},{int(g * 255)},{int(b * 255)}) {i * 100 // (len(stops) - 1)}%"
        for i, (r, g, b) in enumerate(stops)) + ")"


# Magma at 9 stops: FLIP colours its maps with magma; this is only for the legend.
_MAGMA = np.array([[0.001, 0.000, 0.014], [0.113, 0.065, 0.277], [0.316, 0.072, 0.485],
                   [0.512, 0.128, 0.504], [0.716, 0.215, 0.475], [0.904, 0.319, 0.388],
                   [0.990, 0.533, 0.382], [0.996, 0.762, 0.527], [0.987, 0.991, 0.750]])


def downsample(pixels: np.ndarray, max_width: int) -> np.ndarray:
    """Box-filtered to at most `max_width` pixels wide (integer factor), uint8 kept."""
    step = -(-pixels.shape[1] // max_width)  # ceil: 1 keeps every pixel
    if step <= 1:
        return pixels
    h = pixels.shape[0] // step * step
    w = pixels.shape[1] // step * step
    block = pixels[:h, :w].astype(np.float32).reshape(h // step, step, w // step, step, -1)
    return (block.mean(axis=(1, 3)) + 0.5).astype(np.uint8)


def encode(pixels: np.ndarray, fmt: str = "png", quality: int = 82) -> bytes:
    """uint8 HxWx3 as PNG or JPEG bytes."""
    from PIL import Image

    buf = io.BytesIO()
    img = Image.fromarray(np.ascontiguousarray(pixels), "RGB")
    if fmt == "jpeg":
        img.save(buf, format="JPEG", quality=quality, optimize=True)
    else:
        img.save(buf, format="PNG", optimize=True)
    return buf.getvalue()


def data_uri(data: bytes, fmt: str = "png") -> str:
    mime = "image/jpeg" if fmt == "jpeg" else "image/png"
    return f"data:{mime};base64," + base64.b64encode(data).decode("ascii")


def compress_chart_png(png: bytes, max_colours: int = 128) -> bytes:
    """A chart's PNG with a palette (charts have few colours): about a third of the bytes."""
    from PIL import Image

    img = Image.open(io.BytesIO(png)).convert("RGB")
    buf = io.BytesIO()
    img.quantize(colors=max_colours, method=Image.Quantize.MEDIANCUT,
                 dither=Image.Dither.NONE).save(buf, format="PNG", optimize=True)
    return buf.getvalue() if buf.tell() < len(png) else png
