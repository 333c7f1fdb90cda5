"""The matching engine's entry point: :func:`match` two frames, keep every stage.

Stages (section 3.1 of the paper, ``../shared/docs/method.md``): features and
descriptor matches (:mod:`kfcore.matching.features`), ceiling points (eq. 17-19,
:mod:`kfcore.matching.ceiling_points`), rigid fit (eq. 5, :mod:`kfcore.matching.rigid_fit`),
overlap extraction (:mod:`kfcore.matching.overlap`), subblock rebuild (eq. 20,
:mod:`kfcore.matching.subblocks`), mismatched subblocks (eq. 21-22,
:mod:`kfcore.matching.mismatch`), similarity (eq. 23, :mod:`kfcore.matching.similarity`)
and the trust checks of the fit (ceiling-point spread, block support,
:mod:`kfcore.matching.trust`).

Two frames with nothing in common give ``S = 0`` and a ``reason``; only bad
*input* (not an image, wrong size, NaN, a camera of another size, cached
features computed with other parameters) raises a ``ValueError``.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
import math

import numpy as np

from kfcore.camera import Camera
from kfcore.matching.ceiling_points import CeilingPoints, find_ceiling_points
from kfcore.matching.features import FeatureMatches, Features, compute_features, match_features
from kfcore.matching.images import working_size
from kfcore.matching.mismatch import block_thresholds, classify_blocks
from kfcore.matching.overlap import Overlap, blocks_possibly_inside, extract_overlap
from kfcore.matching.params import MatchParams
from kfcore.matching.rigid_fit import RigidFit, fit_rigid_robust
from kfcore.matching.similarity import similarity as _similarity
from kfcore.matching.subblocks import (SearchableBlocks, Subblocks, block_grid, rebuild_subblocks,
                              searchable_blocks)
from kfcore.matching.trust import FitTrust, check_fit_trust

__all__ = ["MatchResult", "PreparedMatch", "align_match", "complete_match", "match",
           "prepare_match", "prepare_overlap", "working_camera"]


@dataclass(eq=False)
class MatchResult:
    """Everything :func:`match` computed, stage by stage.

    Pixel quantities of the stages (keypoints, ``fit.matrix_px``, overlap,
    blocks) are in the *working image* of ``working_camera``; ``dt_px`` is in
    pixels of ``camera`` (the frames as given).

    Attributes
    ----------
    similarity : float
        ``S = N_k * r`` (eq. 23); 0.0 when there is no alignment, no matched
        block, ``r <= 0``, or a fit that fails the trust checks (``trust``).
    n_correct : int
        ``N_k``: matched blocks.
    correlation : float
        ``r``.
    reason : str or None
        Why ``S == 0`` (None otherwise).
    camera : Camera
        The camera of the frames as given.
    working_camera : Camera
        The camera of the working images (``camera`` itself unless downsampled).
    params : MatchParams
    features_a, features_b : Features
    matches : ndarray, (M, 2) int64
        Indices into ``features_a`` / ``features_b``.
    match_distances : ndarray, (M,)
        Descriptor distances.
    ceiling : CeilingPoints or None
        Kept / removed masks over ``matches``.
    fit : RigidFit or None
        Rigid motion of the ceiling from the kept points.
    relative_pose : ndarray or None
        ``(dx, dy, dheading)`` of B in A's body frame, metres / radians.
    overlap : Overlap or None
        Warped A, overlap mask, regions of A and B.
    blocks : Subblocks or None
        Subblock grid with displacement, SAD, texture, status.
    rebuilt_a : ndarray or None
        Rebuilt overlap region of A (B's frame).
    rebuilt_mask : ndarray or None
        Pixels of ``rebuilt_a`` covered by a placed block.
    trust : FitTrust or None
        Ceiling-point spread and block support of the fit
        (:func:`kfcore.matching.trust.check_fit_trust`), once blocks were
        matched; ``n_correct`` and ``correlation`` are kept when it fails.
    """

    similarity: float
    n_correct: int
    correlation: float
    reason: str | None
    camera: Camera
    working_camera: Camera
    params: MatchParams
    features_a: Features
    features_b: Features
    matches: np.ndarray
    match_distances: np.ndarray
    ceiling: CeilingPoints | None = None
    fit: RigidFit | None = None
    relative_pose: np.ndarray | None = None
    overlap: Overlap | None = None
    blocks: Subblocks | None = None
    rebuilt_a: np.ndarray | None = None
    rebuilt_mask: np.ndarray | None = None
    trust: FitTrust | None = None

    # -- derived quantities ---------------------------------------------------
    @property
    def aligned(self) -> bool:
        """True when a rigid motion was found (the stages up to the fit ran)."""
        return self.fit is not None

    @property
    def dH(self) -> float:
        """Heading change ``h_B - h_A``, radians (NaN without alignment)."""
        return float(self.relative_pose[2]) if self.relative_pose is not None else math.nan

    @property
    def dH_deg(self) -> float:
        return math.degrees(self.dH)

    @property
    def dt_m(self) -> np.ndarray:
        """``(dx, dy)`` of B in A's body frame, metres (NaN without alignment)."""
        if self.relative_pose is None:
            return np.full(2, np.nan)
        return np.asarray(self.relative_pose[:2], dtype=np.float64)

    @property
    def dt_px(self) -> np.ndarray:
        """``dt_m`` in pixels of ``camera``: where B's camera centre appears in A, from A's
        principal point (``(du, dv)``, the ``shift_px`` of :func:`kfcore.sim.synthetic.make_pair`)."""
        return self.dt_m * np.array(self.camera.pixels_per_metre)

    @property
    def n_matches(self) -> int:
        return int(self.matches.shape[0])

    @property
    def n_ceiling_points(self) -> int:
        return 0 if self.ceiling is None else self.ceiling.n_kept

    @property
    def points_a(self) -> np.ndarray:
        """Pixel ``(u, v)`` in A's working image of each match."""
        return self.features_a.keypoints[self.matches[:, 0]]

    @property
    def points_b(self) -> np.ndarray:
        return self.features_b.keypoints[self.matches[:, 1]]

    def summary(self) -> dict:
        """Plain-type digest (for tables, JSON, logs)."""
        return {
            "similarity": float(self.similarity), "n_correct": int(self.n_correct),
            "correlation": float(self.correlation), "reason": self.reason,
            "n_features_a": len(self.features_a), "n_features_b": len(self.features_b),
            "n_matches": self.n_matches, "n_ceiling_points": self.n_ceiling_points,
            "residual_px": None if self.fit is None else float(self.fit.residual_px),
            "dH_deg": None if self.fit is None else float(self.dH_deg),
            "dt_px": None if self.fit is None else [float(v) for v in self.dt_px],
            "dt_m": None if self.fit is None else [float(v) for v in self.dt_m],
            "overlap": None if self.overlap is None else float(self.overlap.fraction),
            "blocks": None if self.blocks is None else {
                s: self.blocks.count(s) for s in ("matched", "mismatched", "excluded")},
            "ceiling_spread": None if self.trust is None else float(self.trust.spread),
            "support": None if self.trust is None else float(self.trust.support),
        }


def working_camera(camera: Camera, params: MatchParams) -> Camera:
    """The camera of the working images for frames of ``camera``'s size."""
    ww, wh = working_size(camera.width, camera.height, params.working_width)
    if (ww, wh) == (camera.width, camera.height):
        return camera
    return camera.scaled(ww, wh)


def _features(frame, cached: Features | None, camera: Camera, params: MatchParams,
              name: str) -> Features:
    expected = (camera.height, camera.width)
    if cached is not None:
        if not isinstance(cached, Features):
            raise ValueError(f"features of {name} must be kfcore.Features, got "
                             f"{type(cached).__name__}")
        if cached.feature_key != params.feature_key:
            raise ValueError(f"cached features of {name} were computed with feature settings "
                             f"{cached.feature_key}, the parameters ask for {params.feature_key}")
        if cached.frame_shape != expected:
            raise ValueError(f"cached features of {name} come from a {cached.frame_shape[1]} x "
                             f"{cached.frame_shape[0]} frame but the camera is {camera.width} x "
                             f"{camera.height}")
        if frame is not None and np.shape(frame)[:2] != expected:
            raise ValueError(f"{name} is {np.shape(frame)[1]} x {np.shape(frame)[0]} pixels but "
                             f"its cached features come from a {expected[1]} x {expected[0]} frame")
        return cached
    if frame is None:
        raise ValueError(f"{name} is None and no features were given for it")
    shape = np.shape(frame)
    if len(shape) in (2, 3) and min(shape[:2]) > 0:
        camera.check_frame_size(shape[1], shape[0], name=name)
    return compute_features(frame, params, name=name)


def match(frame_a, frame_b, camera: Camera, params: MatchParams | None = None, *,
          features_a: Features | None = None, features_b: Features | None = None) -> MatchResult:
    """Content-based matching of two upward-looking frames (section 3.1 of the paper).

    Parameters
    ----------
    frame_a, frame_b : array_like or None
        Gray or colour frames, uint8 or float, of ``camera``'s size. May be
        None when the corresponding cached features are given (their working
        image is used; a given frame is then only checked for its size).
    camera : Camera
        Camera of the frames.
    params : MatchParams, optional
        Defaults to ``MatchParams()``.
    features_a, features_b : Features, optional
        Cached :func:`kfcore.matching.features.compute_features` results of the frames,
        computed with the same feature settings (``params.feature_key``).

    Returns
    -------
    MatchResult
        ``similarity == 0`` with a ``reason`` when the frames cannot be aligned
        or share no matched block.

    Raises
    ------
    ValueError
        Bad frames (ndim, channels, empty, dtype, NaN, sizes), a camera that is
        not a :class:`Camera` or of another size than the frames, or cached
        features that do not fit.
    """
    return complete_match(prepare_match(frame_a, frame_b, camera, params,
                                        features_a=features_a, features_b=features_b))


@dataclass(eq=False)
class PreparedMatch:
    """The stages of :func:`match` before the subblock search, and a bound on ``S``.

    Attributes
    ----------
    result : MatchResult
        Filled up to the rigid fit (:func:`align_match`) or up to the overlap
        (:func:`prepare_match`); ``blocks`` is None. ``reason`` already set
        when the match stops before the subblocks (then ``S == 0``).
    searchable : SearchableBlocks or None
        The blocks the subblock stage will search (None until the overlap
        stage ran, and when it will not run).
    bound : float or None
        A tighter bound of ``S`` left by a subblock search that
        :func:`complete_match` abandoned (``must_reach``); None otherwise.
    """

    result: MatchResult
    searchable: SearchableBlocks | None = None
    bound: float | None = None

    @property
    def upper_bound(self) -> float:
        """An upper bound of the final ``S``; 0 when the match stops early.

        After the overlap stage: the number of blocks to search (``N_k``
        counts a subset of them and ``r <= 1``). Before it (right after
        :func:`align_match`): the grid blocks that may lie inside the overlap
        (:func:`kfcore.matching.overlap.blocks_possibly_inside`), a looser bound that
        needs no warping. An abandoned search leaves the smaller ``bound``.
        """
        res = self.result
        if res.reason is not None or res.fit is None:
            return 0.0
        if self.bound is not None:
            return float(self.bound)
        if self.searchable is not None:
            return float(self.searchable.n_todo)
        params, fa = res.params, res.features_a
        origins, _ = block_grid(fa.image.shape, params.block_shape)
        return float(blocks_possibly_inside(res.fit.matrix_px, fa.image.shape, origins,
                                            params.block_shape).sum())


def prepare_match(frame_a, frame_b, camera: Camera, params: MatchParams | None = None, *,
                  features_a: Features | None = None,
                  features_b: Features | None = None) -> PreparedMatch:
    """The cheap stages of :func:`match` (features to overlap) and an upper bound of ``S``.

    ``complete_match(prepare_match(...))`` is ``match(...)``, result for result.
    Same parameters and errors as :func:`match`.
    """
    return prepare_overlap(align_match(frame_a, frame_b, camera, params,
                                       features_a=features_a, features_b=features_b))


def align_match(frame_a, frame_b, camera: Camera, params: MatchParams | None = None, *,
                features_a: Features | None = None,
                features_b: Features | None = None,
                matches: FeatureMatches | None = None) -> PreparedMatch:
    """The stages of :func:`match` up to the rigid fit (descriptor matches, ceiling points).

    No pixel is warped yet; :func:`prepare_overlap` (or :func:`complete_match`
    directly) goes on from here. Same parameters and errors as :func:`match`;
    ``matches`` are the descriptor matches of the two feature sets when already
    found (:func:`kfcore.matching.batch_matches.match_features_many`), else
    :func:`kfcore.matching.features.match_features` finds them.
    """
    params = MatchParams() if params is None else params
    if not isinstance(params, MatchParams):
        raise ValueError(f"params must be a kfcore.MatchParams, got {type(params).__name__}")
    if not isinstance(camera, Camera):
        raise ValueError(f"camera must be a kfcore.Camera, got {type(camera).__name__}")
    fa = _features(frame_a, features_a, camera, params, "frame A")
    fb = _features(frame_b, features_b, camera, params, "frame B")
    wcam = working_camera(camera, params)
    if fa.image.shape != (wcam.height, wcam.width) or fb.image.shape != fa.image.shape:
        raise ValueError(f"working images of A {fa.image.shape} and B {fb.image.shape} do not "
                         f"match the working camera ({wcam.height}, {wcam.width})")

    fm: FeatureMatches = match_features(fa, fb, params) if matches is None else matches
    if len(fm) > params.max_matches:
        best = np.sort(np.argsort(fm.distances, kind="stable")[:params.max_matches])
        fm = FeatureMatches(fm.pairs[best], fm.distances[best])
    result = MatchResult(similarity=0.0, n_correct=0, correlation=0.0, reason=None,
                         camera=camera, working_camera=wcam, params=params, features_a=fa,
                         features_b=fb, matches=fm.pairs, match_distances=fm.distances)
    if len(fa) == 0 or len(fb) == 0:
        which = "A" if len(fa) == 0 else "B"
        result.reason = f"no features in frame {which} (flat or featureless image)"
        return PreparedMatch(result)
    if len(fm) < params.min_matches:
        result.reason = f"too few feature matches: {len(fm)} < {params.min_matches}"
        return PreparedMatch(result)

    pa, pb = result.points_a, result.points_b
    ceiling = find_ceiling_points(pa, pb, wcam, tolerance_px=params.ceiling_tolerance_px,
                                  tolerance_rel=params.ceiling_tolerance_rel,
                                  n_seeds=params.ceiling_seeds)
    result.ceiling = ceiling
    if ceiling.n_kept < params.min_ceiling_points:
        result.reason = (f"too few ceiling points: {ceiling.n_kept} < "
                         f"{params.min_ceiling_points} (of {len(fm)} matches)")
        return PreparedMatch(result)
    kept_idx = np.flatnonzero(ceiling.kept)
    fit = fit_rigid_robust(pa[kept_idx], pb[kept_idx], wcam,
                           tolerance_px=params.fit_tolerance_px,
                           min_points=params.min_ceiling_points)
    final = np.zeros(len(fm), dtype=bool)
    final[kept_idx[fit.inliers]] = True
    ceiling = replace(ceiling, kept=final, removed=~final)
    result.ceiling = ceiling
    if fit.n_points < params.min_ceiling_points:
        result.reason = (f"too few ceiling points after the rigid fit: {fit.n_points} < "
                         f"{params.min_ceiling_points}")
        return PreparedMatch(result)
    result.fit = fit
    result.relative_pose = fit.relative_pose

    return PreparedMatch(result)


def prepare_overlap(prepared: PreparedMatch) -> PreparedMatch:
    """The overlap stage of an :func:`align_match` result: A warped into B, the blocks to search.

    Returns ``prepared``, completed in place (unchanged when the match already
    stopped, or when the overlap stage already ran).
    """
    if not isinstance(prepared, PreparedMatch):
        raise ValueError(f"prepare_overlap needs a PreparedMatch, got {type(prepared).__name__}")
    result = prepared.result
    if result.reason is not None or result.fit is None or result.overlap is not None:
        return prepared
    params, fa, fb = result.params, result.features_a, result.features_b
    overlap = extract_overlap(fa.image_u8, fb.image_u8, result.fit.matrix_px)
    result.overlap = overlap
    if overlap.fraction < params.min_overlap:
        result.reason = (f"overlap too small: {100 * overlap.fraction:.1f} % of the frame < "
                         f"{100 * params.min_overlap:.1f} %")
        return prepared
    prepared.searchable = searchable_blocks(overlap, block_shape=params.block_shape,
                                            texture_threshold=params.texture_threshold)
    return prepared


def complete_match(prepared: PreparedMatch, *,
                   must_reach: float | None = None) -> MatchResult | None:
    """The overlap (when not run yet), subblock, mismatch and similarity stages.

    Parameters
    ----------
    prepared : PreparedMatch
        From :func:`prepare_match` or :func:`align_match`.
    must_reach : float, optional
        Give up as soon as ``S`` can no longer reach this value: the blocks
        are searched in parts, and after each part ``S <= N_k <=`` (blocks
        matched so far + blocks left); once that bound is below
        ``must_reach`` the search stops, ``prepared.bound`` keeps the bound
        and None is returned. Localization passes the best ``S`` found so far.

    Returns
    -------
    MatchResult or None
        The :class:`MatchResult` of :func:`match` (the prepared result,
        completed in place; a result that stopped early is returned as it
        is), or None when ``must_reach`` could not be reached.
    """
    if not isinstance(prepared, PreparedMatch):
        raise ValueError(f"complete_match needs a PreparedMatch, got {type(prepared).__name__}")
    prepare_overlap(prepared)
    result = prepared.result
    if result.reason is not None or prepared.searchable is None or result.blocks is not None:
        return result
    params, wcam, overlap = result.params, result.working_camera, result.overlap
    fb = result.features_b
    stop, stop_after = None, ()
    if must_reach is not None:
        stop, stop_after = _stop_below(prepared, float(must_reach))
    rebuilt = rebuild_subblocks(
        overlap, fb.image_u8, block_shape=params.block_shape, search_radius=params.search_radius,
        sad_method=params.sad_method, texture_threshold=params.texture_threshold,
        searchable=prepared.searchable, stop=stop, stop_after=stop_after,
        tables_b=fb.search_tables, exposure_tolerance=params.exposure_tolerance)
    if rebuilt is None:
        return None
    blocks, rebuilt, rebuilt_mask = rebuilt
    blocks = classify_blocks(blocks, wcam, dh_deg=params.mismatch_dh_deg,
                             dx_px=params.mismatch_dx_px, dy_px=params.mismatch_dy_px)
    result.blocks, result.rebuilt_a, result.rebuilt_mask = blocks, rebuilt, rebuilt_mask
    sim = _similarity(blocks, overlap.warped_a, fb.image_u8)
    result.n_correct, result.correlation = sim.n_correct, sim.correlation
    if sim.n_correct == 0:
        n_in = int(blocks.inside.sum())
        result.reason = ("no matched block" + (f" ({blocks.count('mismatched')} mismatched, "
                                               f"{n_in} inside the overlap)" if n_in else
                                               " (no block fits inside the overlap)"))
        return result
    if sim.correlation <= 0:
        result.reason = f"correlation of the rebuilt overlap is not positive (r = {sim.correlation:.3f})"
        return result
    result.trust = check_fit_trust(
        result.points_b[result.ceiling.kept], blocks, overlap.warped_a, fb.image_u8,
        min_support=params.min_support, support_correlation=params.support_correlation,
        min_ceiling_spread=params.min_ceiling_spread,
        min_bunched_support=params.min_bunched_support)
    if result.trust.reason is not None:
        result.reason = result.trust.reason
        return result
    result.similarity = float(sim.similarity)
    return result


def _stop_below(prepared: PreparedMatch, must_reach: float):
    """``stop`` and ``stop_after`` of :func:`rebuild_subblocks`: ``S`` can no longer reach
    ``must_reach``.

    The bound (matched so far + blocks left) falls below ``must_reach`` only
    once more than ``gap = n_todo - must_reach`` blocks were not matched, so
    the first check comes after ``gap + 1`` blocks, two more a third and two
    thirds of the way through the rest.
    """
    result = prepared.result
    params, wcam = result.params, result.working_camera
    origins, _ = block_grid(result.overlap.warped_a.shape, params.block_shape)
    thr = block_thresholds(origins, params.block_shape, wcam, dh_deg=params.mismatch_dh_deg,
                           dx_px=params.mismatch_dx_px, dy_px=params.mismatch_dy_px)
    n_todo = prepared.searchable.n_todo
    first = max(int(math.floor(n_todo - must_reach / (1.0 + 1e-9))) + 1, 1)
    rest = n_todo - first
    stop_after = (first, first + rest // 3, first + 2 * rest // 3) if rest > 0 else ()

    def stop(done, displacement, valid):
        # the classification of kfcore.matching.mismatch.classify_blocks, on the blocks searched so far
        matched = valid & ~(np.abs(displacement) > thr[done]).any(axis=1)
        bound = int(matched.sum()) + (n_todo - done.size)
        if bound * (1.0 + 1e-9) < must_reach:
            prepared.bound = float(bound)
            return True
        return False

    return stop, stop_after
