"""A weight-free photometric descriptor of the surface in a pre-scan photo.

The laser profiler's exposure, CMOS dynamic range and light intensity depend on how the target
surface reflects light (specular, neutral, dark or mixed), while the room light of the photo
(full, side or dark) must not matter. The descriptor therefore looks at the surface *through*
the room light, with four tools used throughout:

- **Log domain.** A room light multiplies pixel values (also after the camera's gamma curve,
  which is a power law), so in ``log(Y)`` it becomes an additive offset that differences and
  gradients cancel.
- **Illumination surface.** The outer ring of the photo is mostly background. A smooth
  quadratic fitted robustly to the ring's log-luminance models room light times background
  albedo, a side light's gradient included; subtracting it leaves ``R``, the log-reflectance of
  every pixel relative to the background under the same light.
- **Own statistics.** Thresholds are relative to the photo's own background or object median,
  never absolute grey levels, so a dim photo of a black part is not confused with a brightly
  lit photo of a grey one. Ratios stop at about 2x (0.75 in log of gamma-encoded values):
  beyond that the camera clips bright light and the ratio depends on the room light. The one
  absolute level used is the camera's clipping point, which no room light moves.
- **Soft counting.** Histograms spread each value over its two nearest bins and fractions use
  a short ramp instead of a hard threshold, so a few noisy pixels of a dim photo move a feature
  a little instead of switching it on.

Statistics of reflectance are taken on a 3x3-smoothed copy, since dim photos are noisy and
noise would otherwise read as texture; highlights are taken on the unsmoothed one because they
are small. Pixels that differ from the background model in reflectance or chromaticity form
the foreground (the object). A cast shadow also differs, darker but with the table's colour;
a side light makes long, deep ones that would read as a dark part, so table-coloured dark
pixels are dropped when the rest is still most of the object. When fewer than 1.5% of the
pixels differ, the object looks like the background and a central window stands in for it.
Object statistics use the foreground's interior, since the outline mixes object and table.

Feature blocks, in order (see :data:`FEATURE_NAMES`), each with the reason it is there:

1. ``albedo``: quantiles of the object's reflectance relative to the background. Separates
   dark (black, low albedo) from neutral targets whatever the exposure of the photo.
2. ``fg_rel``: histogram of object reflectance around its own median. Its shape tells matte
   (narrow), specular (bright tail) and mixed (bimodal, wide) apart.
3. ``fg_abs``: histogram of object reflectance relative to the background: the albedo level
   of each part of the object.
4. ``highlight``: fractions of object pixels well above the object's median, above the
   table and at the camera's clipping point, of sharp peaks above their 9x9 neighbourhood, and
   how colourless the bright pixels are. Polished metal and glass mirror the room's lamps:
   small, sharp, clipped highlights in the colour of the light; a bright matte patch is larger,
   keeps its own colour, and the sheen of a black part stays below the table.
5. ``dark``: fractions of object pixels far below the background and below the object's own
   median: low-albedo surfaces and the dark half of mixed ones.
6. ``scene``: histogram and percentile spreads of the whole photo's reflectance once the
   illumination surface is removed: the dynamic range the scene itself has.
7. ``contrast``: distribution of reflectance contrast within 8x8 blocks of the object, with
   the share that pixel noise adds removed. Mixed surfaces have strong contrast at that
   scale, matte ones little.
8. ``gradient``: gradient energy of the smoothed reflectance in rings about the object's
   centroid (scaled by its size), relative to the photo's own mean gradient; the ranked
   histogram of its strong edges' directions; the histogram of their directions against the
   direction to the centre; and the mean on the object in log: where the object's edges are
   and how they run (object identity, so its default surface), whatever the object's place
   and in-plane rotation in the frame. On the default world this read the object from the
   photo alone right on 84.0% of the views of a held-out rotation and 83.8% of a held-out
   position (a linear discriminant, 3 seeds), against 51.7% and 73.9% with a fixed 4x4 grid
   and an unranked histogram. Gradients of log values ignore a multiplicative light, and the
   illumination surface is already removed, so a side light's ramp adds none.
9. ``texture``: fine-scale (Laplacian) energy of the smoothed reflectance in the same rings
   relative to its own mean, and its ratio to the gradient energy: dense texture (boards,
   knurling) against smooth faces.
10. ``chroma``: chromaticity (r and g: channels divided by their sum, so free of intensity) of
    the object and the background and their distance, a saturation-weighted hue histogram of
    the object and global r and g histograms. Colour identifies boards, anodised and bare
    metal parts.
11. ``shape``: foreground area fraction and whether the central window stood in for it.

Photos are read at 160x120 (a JPEG decoded at that size, anything larger reduced to it, every
source pixel averaged in, which also averages sensor noise), which keeps one descriptor to a few
milliseconds.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray
from PIL import Image

from scanhd.arrays import BoolArray, Float64Array, FloatArray

F64 = Float64Array
"""The descriptor's measuring precision, short because its arithmetic spells it often."""

# Part of the encoder fingerprint: bump it whenever any computation below changes.
VERSION = "photometric-3"

WIDTH, HEIGHT = 160, 120
RING = 12  # outer pixels that model the background: 10% of each side
RINGS = (0.5, 1.0, 1.5)  # ring bounds, in units of the object's equivalent radius
RADIAL_BINS = 4
BLOCK = 8
FLOOR = 0.02  # noise floor added before the log, relative to the median luma
MIN_FOREGROUND = 0.015  # below this share of departing pixels the central window is used
SHADOW_CHROMA = 0.02  # chromaticity distance under which a dark pixel may be table in shadow
SHADOW_KEEP = 0.5  # shadow-like pixels are dropped when the rest is at least this share
RAMP = 0.1  # width of the soft thresholds, in log reflectance
LUMA = (0.299, 0.587, 0.114)

ALBEDO_QUANTILES = (0.1, 0.25, 0.5, 0.75, 0.9)
# (first centre, last centre, bins) of the soft histograms.
FG_REL_BINS = (-1.5, 0.75, 10)
FG_ABS_BINS = (-2.5, 0.75, 10)
SCENE_BINS = (-2.0, 0.75, 8)
CONTRAST_BINS = (0.0, 0.36, 7)
CHROMA_BINS = (0.15, 0.55, 8)
HIGHLIGHT_STEPS = (0.2, 0.35, 0.5)
ABOVE_BG_STEPS = (0.3, 0.6)
CLIP_LEVELS = (0.9, 0.97)
PEAK_STEPS = (0.15, 0.3)
DARK_STEPS = (-0.5, -0.9, -1.3)
DARK_REL_STEPS = (-0.4, -0.8)
HUE_BINS = 8
ORIENTATION_BINS = 8


def _names() -> tuple[str, ...]:
    names = [f"albedo_q{round(q * 100)}" for q in ALBEDO_QUANTILES]
    names += [f"fg_rel_{i}" for i in range(FG_REL_BINS[2])]
    names += [f"fg_abs_{i}" for i in range(FG_ABS_BINS[2])]
    names += [f"highlight_above_{s}" for s in HIGHLIGHT_STEPS]
    names += [f"highlight_above_bg_{s}" for s in ABOVE_BG_STEPS]
    names += [f"highlight_clipped_{level}" for level in CLIP_LEVELS]
    names += [f"highlight_peak_{s}" for s in PEAK_STEPS]
    names += ["highlight_whiteness"]
    names += [f"dark_below_bg_{-s}" for s in DARK_STEPS]
    names += [f"dark_below_fg_{-s}" for s in DARK_REL_STEPS]
    names += [f"scene_{i}" for i in range(SCENE_BINS[2])]
    names += ["scene_spread_99_50", "scene_spread_50_1", "scene_spread_90_10"]
    names += [f"contrast_{i}" for i in range(CONTRAST_BINS[2])]
    names += ["contrast_mean"]
    names += [f"gradient_ring_{i}" for i in range(len(RINGS) + 1)]
    names += [f"gradient_orientation_rank_{i}" for i in range(ORIENTATION_BINS)]
    names += [f"gradient_radial_{i}" for i in range(RADIAL_BINS)]
    names += ["gradient_level"]
    names += [f"texture_ring_{i}" for i in range(len(RINGS) + 1)]
    names += ["texture_to_gradient"]
    names += ["chroma_fg_r", "chroma_fg_g", "chroma_fg_saturation", "chroma_bg_r", "chroma_bg_g"]
    names += ["chroma_fg_bg_distance"]
    names += [f"chroma_fg_hue_{i}" for i in range(HUE_BINS)]
    names += [f"chroma_r_{i}" for i in range(CHROMA_BINS[2])]
    names += [f"chroma_g_{i}" for i in range(CHROMA_BINS[2])]
    names += ["shape_area", "shape_fallback"]
    return tuple(names)


FEATURE_NAMES: tuple[str, ...] = _names()


class PhotometricDescriptor:
    """Deterministic, lighting-robust surface descriptor of an RGB photo.

    :meth:`describe` maps one photo to a float32 vector of length :attr:`dim`;
    :meth:`describe_batch` stacks them into ``(n, dim)``.
    """

    version = VERSION

    @property
    def dim(self) -> int:
        """Length of one descriptor."""
        return len(FEATURE_NAMES)

    def describe_batch(self, images: Sequence[Image.Image]) -> FloatArray:
        """``(n,)`` photos -> ``(n, dim)`` float32."""
        out = np.empty((len(images), self.dim), dtype=np.float32)
        for row, image in enumerate(images):
            out[row] = self.describe(image)
        return out

    def describe(self, image: Image.Image) -> FloatArray:
        """One photo of any size -> ``(dim,)`` float32."""
        rgb = _downscale(image)
        smooth_rgb = _box_mean(rgb, 1)
        luma = _luma(rgb)
        smooth_luma = _luma(smooth_rgb)
        # A noise floor relative to the photo's own level keeps the log of black pixels from
        # exploding in dim photos without tying the descriptor to an absolute grey level.
        floor = FLOOR * float(_quantiles(smooth_luma[::2, ::2], (0.5,))[0]) + 1e-4
        log_luma = np.log(luma + floor)
        smooth_log = np.log(smooth_luma + floor)
        chroma = smooth_rgb[:2] / (smooth_rgb.sum(axis=0) + 3.0 * floor)
        saturation = _saturation(smooth_rgb)

        illumination, ring_inliers = _illumination(smooth_log)
        reflectance = log_luma - illumination
        smooth = smooth_log - illumination
        bg_chroma = np.array([_quantiles(plane[ring_inliers], (0.5,))[0] for plane in chroma])
        foreground, fallback = _foreground(smooth, chroma, bg_chroma)
        core = _interior(foreground)

        object_smooth = smooth[core]
        quantiles = _quantiles(object_smooth, ALBEDO_QUANTILES)
        median = float(quantiles[2])
        return np.concatenate(
            [
                quantiles,
                _soft_histogram(object_smooth - median, FG_REL_BINS),
                _soft_histogram(object_smooth, FG_ABS_BINS),
                _highlights(reflectance, luma, core, median, saturation),
                _darks(object_smooth, median),
                _scene(smooth),
                _contrast(reflectance, smooth, foreground),
                *_structure(smooth, foreground),
                _chroma(chroma, smooth_rgb, saturation, core, bg_chroma),
                [foreground.mean(), float(fallback)],
            ]
        ).astype(np.float32)


def _downscale(image: Image.Image) -> F64:
    """Any photo -> ``(3, HEIGHT, WIDTH)`` float64 in [0, 1], channel planes contiguous."""
    if image.mode != "RGB":
        image = image.convert("RGB")
    # Integer box reduction first: several times faster than a general resize, same average.
    factor = min(image.width // WIDTH, image.height // HEIGHT)
    if factor > 1:
        image = image.reduce(factor)
    if image.size != (WIDTH, HEIGHT):
        image = image.resize((WIDTH, HEIGHT), Image.Resampling.BOX)
    # One pass from the bytes to contiguous float64 planes: the same quotients as converting,
    # transposing and dividing one after the other.
    planes = np.empty((3, HEIGHT, WIDTH), dtype=np.float64)
    np.divide(np.asarray(image).transpose(2, 0, 1), 255.0, out=planes)
    return planes


def _luma(rgb: F64) -> F64:
    """``(3, H, W)`` -> ``(H, W)`` Rec. 601 luma."""
    luma: F64 = LUMA[0] * rgb[0] + LUMA[1] * rgb[1] + LUMA[2] * rgb[2]
    return luma


def _ring_mask() -> BoolArray:
    """``(HEIGHT, WIDTH)``, True on the outer ring that models the background."""
    mask = np.zeros((HEIGHT, WIDTH), dtype=bool)
    mask[:RING, :] = mask[-RING:, :] = mask[:, :RING] = mask[:, -RING:] = True
    return mask


def _quadratic_basis() -> F64:
    """``(HEIGHT * WIDTH, 6)``: 1, x, y, x^2, xy, y^2 with coordinates in [-1, 1]."""
    y, x = np.mgrid[-1 : 1 : HEIGHT * 1j, -1 : 1 : WIDTH * 1j]
    return np.stack([np.ones_like(x), x, y, x * x, x * y, y * y], axis=-1).reshape(-1, 6)


def _centre_mask() -> BoolArray:
    mask = np.zeros((HEIGHT, WIDTH), dtype=bool)
    mask[HEIGHT // 4 : -HEIGHT // 4, WIDTH // 4 : -WIDTH // 4] = True
    return mask


RING_MASK = _ring_mask()
# Every other ring pixel is plenty for six coefficients and halves the fit's cost.
RING_INDEX = np.flatnonzero(RING_MASK)[::2]
BASIS = _quadratic_basis()
RING_BASIS = BASIS[RING_INDEX]
RING_NORMAL = RING_BASIS.T @ RING_BASIS
CENTRE_MASK = _centre_mask()


def _illumination(log_luma: F64) -> tuple[F64, BoolArray]:
    """Fit room light x background albedo to the outer ring.

    A quadratic in log space follows a side light's gradient across the frame. The fit is
    repeated without the ring pixels it explains worst, since the object can reach into the
    ring. ``(HEIGHT, WIDTH)`` -> illumination surface and ring inliers, both that shape.
    """
    ring_values = log_luma.reshape(-1)[RING_INDEX]
    use = np.ones(RING_INDEX.size, dtype=bool)
    for refit in (False, True):
        # Normal equations: six unknowns, so a 6x6 solve instead of a least-squares SVD. The
        # first fit takes every ring pixel, whose normal matrix is fixed.
        basis = RING_BASIS[use] if refit else RING_BASIS
        normal = basis.T @ basis if refit else RING_NORMAL
        coefficients = np.linalg.solve(normal, basis.T @ ring_values[use])
        residual = np.abs(ring_values - RING_BASIS @ coefficients)
        spread = 1.4826 * float(_quantiles(residual[use], (0.5,))[0])
        use = residual <= max(2.5 * spread, 0.05)
    inliers = np.zeros(HEIGHT * WIDTH, dtype=bool)
    inliers[RING_INDEX[use]] = True
    surface = (BASIS @ coefficients).reshape(HEIGHT, WIDTH)
    return surface, inliers.reshape(HEIGHT, WIDTH)


def _foreground(reflectance: F64, chroma: F64, bg_chroma: F64) -> tuple[BoolArray, bool]:
    """Pixels whose reflectance or chromaticity departs from the background, and whether the
    central window stood in for them.

    A cast shadow departs too: darker, with the table's chromaticity. Such pixels are left out
    when the rest still makes up most of the object (a lit part with its shadow); when they
    are most of it, they are the part itself (a black part on a grey table) and stay.
    """
    chroma_distance = np.abs(chroma[0] - bg_chroma[0]) + np.abs(chroma[1] - bg_chroma[1])
    departs = (np.abs(reflectance) > 0.2) | (chroma_distance > 0.04)
    # A 3x3 majority vote drops isolated noisy pixels, which dim photos have many of.
    mask = _box_mean(departs.astype(np.float64), 1) > 0.5
    if mask.mean() < MIN_FOREGROUND:
        return CENTRE_MASK, True
    shadow_like = (reflectance < -0.2) & (chroma_distance < SHADOW_CHROMA)
    lit = mask & ~shadow_like
    if lit.sum() >= SHADOW_KEEP * mask.sum():
        return lit, False
    return mask, False


def _interior(foreground: BoolArray) -> BoolArray:
    """Foreground pixels whose 3x3 neighbourhood is all foreground.

    The object's outline mixes it with the table in the downscaled pixels, which would read as
    highlights on a black part or as dark spots on a white one. A part too thin to have an
    interior (a quarter of its pixels) keeps its outline.
    """
    interior = _box_mean(foreground.astype(np.float64), 1) > 0.99
    return interior if interior.sum() * 4 >= foreground.sum() else foreground


def _box_mean(values: F64, radius: int) -> F64:
    """``(..., H, W)`` -> mean over each ``(2 radius + 1)`` square window of each ``(H, W)``
    plane, edges reflected (all planes in one pass)."""
    size = 2 * radius + 1
    height, width = values.shape[-2:]
    # Separable and in place: shifted rows summed, then shifted columns of that. Only the rows
    # are padded for the first pass and the columns of its sums for the second, which adds
    # the same numbers in the same order as padding both first (np.pad), at a third the cost.
    padded = _reflect_pad(values, radius, axis=-2)
    rows = padded[..., :height, :].copy()
    for shift in range(1, size):
        rows += padded[..., shift : shift + height, :]
    padded = _reflect_pad(rows, radius, axis=-1)
    total = padded[..., :width].copy()
    for shift in range(1, size):
        total += padded[..., shift : shift + width]
    total /= size * size
    return total


def _reflect_pad(values: F64, radius: int, axis: int) -> F64:
    """``values`` padded by ``radius`` on both ends of ``axis`` (-2 or -1), reflected about
    the edge samples as ``np.pad``'s ``reflect`` does (``2 1 | 0 1 2 ... | n-2 n-3``)."""
    length = values.shape[axis]
    shape = list(values.shape)
    shape[axis] += 2 * radius
    padded = np.empty(shape, dtype=values.dtype)
    source, target = np.moveaxis(values, axis, 0), np.moveaxis(padded, axis, 0)
    target[radius : radius + length] = source
    for step in range(1, radius + 1):
        target[radius - step] = source[step]
        target[radius + length - 1 + step] = source[length - 1 - step]
    return padded


def _quantiles(values: F64, levels: tuple[float, ...]) -> F64:
    """Nearest-rank quantiles of any-shaped ``values`` -> ``(len(levels),)``, one partition."""
    flat = values.reshape(-1)
    ranks = [round(level * (flat.size - 1)) for level in levels]
    return np.partition(flat, ranks)[ranks]


def _soft_histogram(values: F64, bins: tuple[float, float, int]) -> F64:
    """Fractions of ``values`` near each of ``bins`` evenly spaced centres.

    Each value is shared linearly between its two nearest centres; values beyond the outer
    centres count fully there.
    """
    first, last, count = bins
    position = (np.clip(values, first, last) - first) / (last - first) * (count - 1)
    low = np.minimum(position.astype(np.int64), count - 2)
    upper = position - low
    weights = np.bincount(low, 1.0 - upper, minlength=count)
    weights[1:] += np.bincount(low, upper, minlength=count - 1)[: count - 1]
    return weights / max(values.size, 1)


def _soft_fraction_above(values: F64, threshold: float) -> float:
    return float(np.clip((values - threshold) / RAMP + 0.5, 0.0, 1.0).mean())


def _highlights(
    reflectance: F64, luma: F64, foreground: BoolArray, median: float, saturation: F64
) -> F64:
    """Block 4: bright fractions, sharp local peaks and the whiteness of bright pixels.

    A mirror reflects the room's lamps, which are far brighter than any lit matte surface:
    such pixels rise above the table and clip the camera in every room light, while the
    satin sheen of a black part stays below the table. Clipping is measured on the raw
    luma, the one absolute level here, because the camera clips at a fixed value.
    """
    bright = reflectance[foreground] - median
    above = [_soft_fraction_above(bright, step) for step in HIGHLIGHT_STEPS]
    above_bg = [_soft_fraction_above(reflectance[foreground], step) for step in ABOVE_BG_STEPS]
    object_luma = luma[foreground]
    clipped = [float((object_luma >= level).mean()) for level in CLIP_LEVELS]
    peak = (reflectance - _box_mean(reflectance, 4))[foreground]
    peaks = [_soft_fraction_above(peak, step) for step in PEAK_STEPS]
    # Weighted by how bright each pixel is, so the feature fades out instead of jumping when
    # an object has no highlight at all.
    weight = np.clip((bright - HIGHLIGHT_STEPS[0]) / RAMP + 0.5, 0.0, 1.0)
    whiteness = float(((1.0 - saturation[foreground]) * weight).sum() / (weight.sum() + 1.0))
    return np.array([*above, *above_bg, *clipped, *peaks, whiteness])


def _darks(object_smooth: F64, median: float) -> F64:
    """Block 5: fractions far below the background and below the object's own median."""
    below_bg = [_soft_fraction_above(-object_smooth, -step) for step in DARK_STEPS]
    relative = median - object_smooth
    below_fg = [_soft_fraction_above(relative, -step) for step in DARK_REL_STEPS]
    return np.array(below_bg + below_fg)


def _scene(smooth: F64) -> F64:
    """Block 6: whole-photo reflectance histogram and percentile spreads."""
    # Every other pixel of a smoothed image: the same statistics at half the cost.
    sample = smooth[::2, ::2].reshape(-1)
    p1, p10, p50, p90, p99 = _quantiles(sample, (0.01, 0.1, 0.5, 0.9, 0.99))
    spreads = [min(p99 - p50, 0.75), p50 - p1, p90 - p10]
    return np.concatenate([_soft_histogram(sample, SCENE_BINS), spreads])


def _contrast(reflectance: F64, smooth: F64, foreground: BoolArray) -> F64:
    """Block 7: reflectance contrast in 8x8 blocks that are mostly object, noise removed.

    Pixel noise adds to a block's variance; what the 3x3 smoothing took away from the block
    (``reflectance - smooth``) is mostly that noise, of which about 1/8 survives smoothing, so
    that share is subtracted. Without it a dim photo of a flat part reads as textured.
    """
    rows, cols = HEIGHT // BLOCK, WIDTH // BLOCK
    variance = smooth.reshape(rows, BLOCK, cols, BLOCK).var(axis=(1, 3))
    residual = (reflectance - smooth).reshape(rows, BLOCK, cols, BLOCK)
    noise = np.square(residual).mean(axis=(1, 3))
    stds = np.sqrt(np.maximum(variance - noise / 8.0, 0.0))
    coverage = foreground.reshape(rows, BLOCK, cols, BLOCK).mean(axis=(1, 3))
    # A thin object covers no block by half; its most covered blocks stand in then.
    chosen = stds[coverage >= min(0.5, float(coverage.max()))]
    return np.concatenate([_soft_histogram(chosen, CONTRAST_BINS), [chosen.mean()]])


def _structure(reflectance: F64, foreground: BoolArray) -> tuple[F64, F64]:
    """Blocks 8 and 9: gradient and texture energy by ring about the object, edge directions.

    Nothing here depends on where the object lies or how it is turned in the frame: rings are
    centred on the foreground's centroid and scaled by its equivalent radius, the orientation
    histogram is ranked (its shape, one dominant direction or many, not which direction), and
    the radial histogram measures each edge against the direction to the centre (outline edges
    run across it, inner ones any way).
    """
    dy, dx = _gradient(reflectance)
    # np.hypot guards against overflow that gradients of log values never reach, at ten times
    # the cost of the square root.
    magnitude = np.sqrt(dx * dx + dy * dy)
    mean_magnitude = float(magnitude.mean()) + 1e-6
    rows, cols = np.nonzero(foreground)
    centre_y, centre_x = (rows.mean(), cols.mean()) if len(rows) else (HEIGHT / 2, WIDTH / 2)
    radius = np.sqrt(max(len(rows), 1) / np.pi)
    offset_y, offset_x = _ROWS - centre_y, _COLS - centre_x
    ring = np.searchsorted(
        np.asarray(RINGS), np.sqrt(offset_y * offset_y + offset_x * offset_x) / radius
    )
    # Edges, not the noise of flat areas, set the directions: only pixels above the mean
    # gradient vote, weighted by squared magnitude. Directions are taken modulo 180 degrees:
    # an edge is the same edge whichever side is brighter.
    strong = magnitude > mean_magnitude
    direction = np.arctan2(dy[strong], dx[strong])
    energy = np.square(magnitude[strong])
    orientation = _direction_histogram(direction, energy, ORIENTATION_BINS)
    towards_centre = np.arctan2(offset_y[strong], offset_x[strong])
    radial = _direction_histogram(direction - towards_centre, energy, RADIAL_BINS)
    gradient = np.concatenate(
        [
            _ring_means(magnitude, ring) / mean_magnitude,
            np.sort(orientation)[::-1],
            radial,
            [np.log(float(magnitude[foreground].mean()) + 1e-4)],
        ]
    )

    laplacian = np.zeros_like(reflectance)
    laplacian[1:-1, 1:-1] = np.abs(
        4 * reflectance[1:-1, 1:-1]
        - reflectance[:-2, 1:-1]
        - reflectance[2:, 1:-1]
        - reflectance[1:-1, :-2]
        - reflectance[1:-1, 2:]
    )
    mean_laplacian = float(laplacian.mean()) + 1e-6
    texture = np.concatenate(
        [_ring_means(laplacian, ring) / mean_laplacian, [np.log(mean_laplacian / mean_magnitude)]]
    )
    return gradient, texture


_ROWS, _COLS = np.mgrid[0:HEIGHT, 0:WIDTH].astype(np.float64)


def _gradient(values: F64) -> tuple[F64, F64]:
    """``np.gradient`` of a ``(H, W)`` plane at unit spacing, ``(d/dy, d/dx)``: central
    differences halved inside, one-sided ones at the edges; the same numbers without its
    generic set-up."""
    dy = np.empty_like(values)
    np.subtract(values[2:], values[:-2], out=dy[1:-1])
    dy[1:-1] /= 2.0
    np.subtract(values[1], values[0], out=dy[0])
    np.subtract(values[-1], values[-2], out=dy[-1])
    dx = np.empty_like(values)
    np.subtract(values[:, 2:], values[:, :-2], out=dx[:, 1:-1])
    dx[:, 1:-1] /= 2.0
    np.subtract(values[:, 1], values[:, 0], out=dx[:, 0])
    np.subtract(values[:, -1], values[:, -2], out=dx[:, -1])
    return dy, dx


def _direction_histogram(angles: F64, weights: F64, bins: int) -> F64:
    """Weighted histogram of ``angles`` modulo 180 degrees in ``bins`` bins, summing to 1."""
    index = np.minimum((np.mod(angles, np.pi) * (bins / np.pi)).astype(np.int64), bins - 1)
    counts = np.bincount(index, weights, minlength=bins)
    shares: F64 = counts / (counts.sum() + 1e-12)
    return shares


def _ring_means(values: F64, ring: NDArray[np.int64]) -> F64:
    """``(HEIGHT, WIDTH)`` values, ring index per pixel -> mean per ring ``(len(RINGS) + 1,)``."""
    sums = np.bincount(ring.ravel(), values.ravel(), minlength=len(RINGS) + 1)
    counts = np.bincount(ring.ravel(), minlength=len(RINGS) + 1)
    means: F64 = sums / np.maximum(counts, 1)
    return means


def _saturation(rgb: F64) -> F64:
    """``(3, H, W)`` -> ``(H, W)`` HSV saturation."""
    high = np.maximum(np.maximum(rgb[0], rgb[1]), rgb[2])
    low = np.minimum(np.minimum(rgb[0], rgb[1]), rgb[2])
    saturation: F64 = (high - low) / (high + 1e-3)
    return saturation


def _chroma(chroma: F64, rgb: F64, saturation: F64, foreground: BoolArray, bg_chroma: F64) -> F64:
    """Block 10: object and background chromaticity, object hue, global r and g histograms."""
    fg_mean = chroma[:, foreground].mean(axis=1)
    object_saturation = saturation[foreground]
    red, green, blue = rgb[:, foreground]
    hue = np.arctan2(np.sqrt(3.0) * (green - blue), 2 * red - green - blue)
    bins = np.minimum(((hue + np.pi) * (HUE_BINS / (2 * np.pi))).astype(np.int64), HUE_BINS - 1)
    hues = np.bincount(bins, object_saturation, minlength=HUE_BINS) / object_saturation.size
    return np.concatenate(
        [
            fg_mean,
            [object_saturation.mean()],
            bg_chroma,
            [np.abs(fg_mean - bg_chroma).sum()],
            hues,
            # Every other pixel of the smoothed chromaticity: the same histogram, half the cost.
            _soft_histogram(chroma[0, ::2, ::2].reshape(-1), CHROMA_BINS),
            _soft_histogram(chroma[1, ::2, ::2].reshape(-1), CHROMA_BINS),
        ]
    )
