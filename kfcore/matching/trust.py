"""Stage 8: can the rigid fit be trusted? Ceiling-point spread and block support.

``S = N_k * r`` (eq. 23) counts the blocks that agree with the rigid fit (eq. 5).
On a ceiling whose texture repeats (a tile grid, rows of identical lamps) a fit
that is wrong still keeps a few blocks by chance, and ``S`` is then small but
positive. Two figures of a match tell such a fit from a right one:

**Block support** ``N_s / K``: the share of the overlap's textured blocks (the
``K`` blocks the SAD search of eq. 20 compared, ``Subblocks.searched``) that
*support* the fit: matched (eq. 21-22) and placed on the same content, i.e. the
Pearson correlation of the block of warped A with the block of B it was placed
on is at least ``support_correlation``. A right fit is confirmed across the
overlap, except where walls, furniture or lamps at another height break it; a
wrong one keeps only the blocks that chance or repeated texture lets through,
and those are mostly not the same content. (``N_k / K`` alone is a weak
figure: where the SAD minima of unrelated texture fall anywhere in the search
window, chance alone matches 10-15 % of the blocks at 320 x 240, as many as a
true pair with walls keeps; few of those correlate.) Measured on the real
ceiling pairs (``../shared/data/real/ceiling_pairs``), default parameters: the
true pairs have a support of 13.5-93 %, the non-pair that passed every other
test 0.5 % (its ``N_k / K`` was 3.4 %).

**Ceiling-point spread**: how far the kept ceiling points (eq. 17-19) spread
over the image. The consistency test of eq. 17-19 compares *distances* between
points; points bunched in one spot have short distances, which agree between A
and B whatever the motion (the tolerance ``3 px + 2 %`` is then a large share
of them), so a cluster at one grid crossing of A finds a "consistent" partner
cluster at a crossing of B. Bunched points are no proof that the fit is wrong
(the simulator's views that share only a strip of ceiling are aligned right by
a short line of points along one edge), so a fit carried by bunched points is
kept when the blocks confirm it clearly: it needs ``min_bunched_support``
instead of ``min_support``.

The spread is ``sqrt(12 sqrt(det C) / (W H))`` with ``C`` the covariance of the
points' pixel positions in B's working image (``W x H``): the square root of
the area of the points' one-sigma ellipse over that of points spread evenly
over the whole image. 1 for points covering the frame evenly, 0.5 for a
quarter of it, 0 for one spot or a line.

A fit that fails either check gets ``S = 0`` and a ``reason``; ``N_k`` and
``r`` are kept (they say how close it came).
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np

from kfcore.matching.subblocks import Subblocks, gather_blocks

__all__ = ["FitTrust", "ceiling_spread", "block_correlations", "check_fit_trust"]


@dataclass(frozen=True)
class FitTrust:
    """Result of :func:`check_fit_trust`.

    Attributes
    ----------
    spread : float
        :func:`ceiling_spread` of the ceiling points kept by the fit.
    n_matched : int
        ``N_k``, matched blocks.
    n_supporting : int
        ``N_s``: matched blocks that correlate with their match by at least
        ``support_correlation``.
    n_textured : int
        ``K``: blocks of the overlap the SAD search compared (inside, textured).
    support : float
        ``N_s / K`` (0 when ``K == 0``).
    bunched : bool
        ``spread < min_ceiling_spread``.
    reason : str or None
        Why the fit is not trusted (None when it is).
    """

    spread: float
    n_matched: int
    n_supporting: int
    n_textured: int
    support: float
    bunched: bool
    reason: str | None

    @property
    def trusted(self) -> bool:
        return self.reason is None


def ceiling_spread(points_px, image_shape) -> float:
    """How far points spread over an image: ``sqrt(12 sqrt(det C) / (W H))``.

    Parameters
    ----------
    points_px : array_like, (n, 2)
        Pixel ``(u, v)`` of the points.
    image_shape : (int, int)
        ``(H, W)`` of the image.

    Returns
    -------
    float
        1 for points spread evenly over the whole image, smaller for points
        covering less of it, 0 for fewer than 3 points, one spot or a line.

    Raises
    ------
    ValueError
        When the points do not have shape (n, 2), hold NaN, or the image shape
        is not two positive sizes.
    """
    p = np.asarray(points_px, dtype=np.float64)
    if p.ndim != 2 or p.shape[1:] != (2,):
        raise ValueError(f"points must have shape (n, 2), got {p.shape}")
    if not np.isfinite(p).all():
        raise ValueError("point coordinates contain NaN or infinite values")
    if len(image_shape) != 2 or min(image_shape) <= 0:
        raise ValueError(f"image_shape must be (height, width) > 0, got {tuple(image_shape)}")
    if p.shape[0] < 3:
        return 0.0
    d = p - p.mean(axis=0)
    sxx = float(np.mean(d[:, 0] * d[:, 0]))
    syy = float(np.mean(d[:, 1] * d[:, 1]))
    sxy = float(np.mean(d[:, 0] * d[:, 1]))
    det = max(sxx * syy - sxy * sxy, 0.0)
    h, w = image_shape
    return float(math.sqrt(12.0 * math.sqrt(det) / (float(w) * float(h))))


def block_correlations(blocks: Subblocks, warped_a: np.ndarray, image_b: np.ndarray,
                       which: np.ndarray | None = None) -> np.ndarray:
    """Pearson correlation of each block of warped A with the block of B it was placed on.

    Parameters
    ----------
    blocks : Subblocks
        Searched blocks (origins and displacements).
    warped_a, image_b : ndarray, (H, W)
        A warped into B's frame, and B (the images of the SAD search).
    which : ndarray, (K,) bool, optional
        The blocks to correlate (default: the matched ones).

    Returns
    -------
    ndarray, (n,) float64
        One value per selected block, in grid order; 0 where either block is
        constant.
    """
    idx = np.flatnonzero(blocks.matched if which is None else which)
    if idx.size == 0:
        return np.zeros(0)
    org = blocks.origins[idx]
    pa = gather_blocks(warped_a, org, blocks.block_shape).reshape(idx.size, -1)
    pb = gather_blocks(image_b, org + blocks.displacement[idx], blocks.block_shape)
    pa = pa.astype(np.float64)
    pb = pb.reshape(idx.size, -1).astype(np.float64)
    pa -= pa.mean(axis=1, keepdims=True)
    pb -= pb.mean(axis=1, keepdims=True)
    num = np.einsum("ij,ij->i", pa, pb)
    den = np.sqrt(np.einsum("ij,ij->i", pa, pa) * np.einsum("ij,ij->i", pb, pb))
    out = np.zeros(idx.size)
    ok = den > 1e-9
    out[ok] = num[ok] / den[ok]
    return out


def check_fit_trust(points_b, blocks: Subblocks, warped_a: np.ndarray, image_b: np.ndarray, *,
                    min_support: float, support_correlation: float, min_ceiling_spread: float,
                    min_bunched_support: float) -> FitTrust:
    """The two trust checks of a fit whose blocks were searched and classified.

    Parameters
    ----------
    points_b : array_like, (n, 2)
        The fit's ceiling points in B's working image.
    blocks : Subblocks
        Classified blocks (:func:`kfcore.matching.mismatch.classify_blocks`).
    warped_a, image_b : ndarray, (H, W)
        A warped into B's frame, and B's working image.
    min_support, support_correlation, min_ceiling_spread, min_bunched_support : float
        The :class:`kfcore.matching.params.MatchParams` fields of the same names.

    Returns
    -------
    FitTrust
        ``reason`` set when the points are bunched (``spread <
        min_ceiling_spread``) and the support is below ``min_bunched_support``,
        or when the support is below ``min_support``.
    """
    spread = ceiling_spread(points_b, image_b.shape)
    n_matched = int(np.count_nonzero(blocks.matched))
    n_supporting = int(np.count_nonzero(block_correlations(blocks, warped_a, image_b)
                                        >= support_correlation))
    n_textured = int(np.count_nonzero(blocks.searched))
    support = n_supporting / n_textured if n_textured else 0.0
    bunched = spread < min_ceiling_spread
    of = f"{100 * support:.1f} % of the overlap's textured blocks ({n_supporting} of {n_textured})"
    reason = None
    if bunched and support < min_bunched_support:
        reason = (f"ceiling points bunched in one spot (spread {spread:.2f} of the image < "
                  f"{min_ceiling_spread:.2f}) and only {of} agree with the fit (bunched points "
                  f"need {100 * min_bunched_support:.0f} %)")
    elif support < min_support:
        reason = f"rotation supported by {of}, fewer than {100 * min_support:.0f} %"
    return FitTrust(spread=spread, n_matched=n_matched, n_supporting=n_supporting,
                    n_textured=n_textured, support=support, bunched=bunched, reason=reason)
