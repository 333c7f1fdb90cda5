"""The tables the fast block search reads: integral images, tile-sum maps, exact SADs.

:class:`ImageTables` holds the tile-sum maps of one image (B's side; computed
once and reused by every search against that image). ``_Arithmetic`` is the
working set of one fast search of a pair: working copies, integral images,
dtypes, and the exact SAD of single candidates (the same sums as the full
search computes, see :mod:`kfcore.matching.sad`).
"""

from __future__ import annotations

import cv2
import numpy as np

from kfcore.matching.sad_inputs import _CACHE_ELEMENTS, _check_image, window_view

__all__ = ["ImageTables"]


class ImageTables:
    """The tables of one image that the fast search reads on B's side.

    The tile-sum maps of B (zero-padded for the radius search) depend only on
    the image, so they are computed once here and reused by every search
    against it: :class:`kfcore.matching.features.Features` keeps one for its working
    image (``search_tables``), and localization searches each frame against
    many keyframes. Only what a search asked for is kept (for the default
    radius search: one padded map of 4 x 4 tile sums, int16).

    Parameters
    ----------
    image : ndarray, (H, W) uint8
        The image (kept by reference: it must not change afterwards).

    Raises
    ------
    ValueError
        When ``image`` is not a 2-D uint8 array (the tables serve the exact
        integer arithmetic of uint8 pairs only).
    """

    def __init__(self, image):
        image = _check_image(image, "image")
        if image.dtype != np.uint8:
            raise ValueError(f"ImageTables need a uint8 image, got dtype {image.dtype}")
        self.image = image
        self._integral = None
        self._plain = {}
        self._padded = {}

    @property
    def integral(self) -> np.ndarray:
        """Integral image (int32 while its sums fit, else int64), computed on first use."""
        if self._integral is None:
            self._integral = _integral_int(self.image)
        return self._integral

    def _box_sums(self, h, w):
        if 255 * h * w <= 32767:          # int16 sums: a box filter, no integral image
            return _box_sums(None, h, w, self.image)
        return _box_sums(self.integral, h, w)

    def tile_map(self, h: int, w: int) -> np.ndarray:
        """``out[y, x] = sum image[y:y+h, x:x+w]`` at every position (computed once)."""
        key = (h, w)
        if key not in self._plain:
            rows, cols = self.image.shape[0] - h + 1, self.image.shape[1] - w + 1
            for (ph, pw, pad), padded in self._padded.items():
                if (ph, pw) == key:       # the interior of a padded copy: no second copy
                    (top, _), (left, _) = pad
                    self._plain[key] = padded[top:top + rows, left:left + cols]
                    break
            else:
                self._plain[key] = self._box_sums(h, w)
        return self._plain[key]

    def padded_tile_map(self, h: int, w: int, pad) -> np.ndarray:
        """:meth:`tile_map` padded with zeros: ``pad = ((top, bottom), (left, right))``."""
        key = (h, w, pad)
        if key not in self._padded:
            plain = self._plain.get((h, w))
            self._padded[key] = _padded(self._box_sums(h, w) if plain is None else plain, pad)
        return self._padded[key]


def _integral_int(img: np.ndarray) -> np.ndarray:
    """Integral image of a uint8 image: int32 (cv2) while its sums fit, else int64."""
    if 255 * img.size >= 2**31:
        out = np.zeros((img.shape[0] + 1, img.shape[1] + 1), np.int64)
        np.cumsum(np.cumsum(img, axis=0, dtype=np.int64), axis=1, out=out[1:, 1:])
        return out
    return cv2.integral(img, sdepth=cv2.CV_32S)


def _box_sums(integral: np.ndarray | None, h: int, w: int, image_u8=None) -> np.ndarray:
    """``out[y, x] = sum img[y:y+h, x:x+w]`` at every position, in a compact dtype.

    uint8 images whose ``h x w`` sums fit int16 give int16; with ``image_u8``
    given they come from an un-normalised box filter (integer sums, exact, the
    same values as the integral image gives, in one pass; ``integral`` may
    then be None).
    """
    if (image_u8 is not None or integral.dtype != np.float64) and 255 * h * w <= 32767:
        if image_u8 is not None:
            rows, cols = image_u8.shape[0] - h + 1, image_u8.shape[1] - w + 1
            out = cv2.boxFilter(image_u8, cv2.CV_16S, (w, h), anchor=(0, 0), normalize=False,
                                borderType=cv2.BORDER_CONSTANT)
            return out[:rows, :cols]
        out = (integral[h:, w:] - integral[:-h, w:]) - (integral[h:, :-w] - integral[:-h, :-w])
        return out.astype(np.int16)
    return (integral[h:, w:] - integral[:-h, w:]) - (integral[h:, :-w] - integral[:-h, :-w])


def _padded(image: np.ndarray, pad) -> np.ndarray:
    """``np.pad(image, pad)`` (zeros), without numpy.pad's set-up cost."""
    (top, bottom), (left, right) = pad
    h, w = image.shape
    out = np.zeros((top + h + bottom, left + w + right), image.dtype)
    out[top:top + h, left:left + w] = image
    return out


class _Arithmetic:
    """Working copies, integral images and dtypes of one fast search.

    uint8 pairs: exact integer arithmetic (pixel differences ``|a - b|`` of
    uint8 are exact in uint8, sums of at most ``255 * M * N < 2**31`` exact in
    int32); SADs and bounds kept in uint16 when ``255 * M * N`` fits, else
    int32/int64. B's tables come from ``tables_b`` when given.
    Anything else: float64 throughout.
    """

    def __init__(self, image_a, image_b, block, tables_b: ImageTables | None = None):
        self.block = block
        m, n = block
        self.integer = image_a.dtype == np.uint8 and image_b.dtype == np.uint8
        if self.integer:
            self.tables_b = ImageTables(image_b) if tables_b is None else tables_b
            self.a, self.b = image_a, image_b
            self.ia = _integral_int(image_a)
            peak = 255 * m * n
            self.sad_dtype = (np.uint16 if peak <= 65535 else
                              np.int32 if peak < 2**31 else np.int64)
            self.tol = 0
        else:
            self.tables_b = None
            self.a, self.b = image_a.astype(np.float64), image_b.astype(np.float64)
            self.ia = cv2.integral(self.a, sdepth=cv2.CV_64F)
            self.ib = cv2.integral(self.b, sdepth=cv2.CV_64F)
            self.sad_dtype = np.float64
            # Rounding: every integral value, tile sum and block SAD is a sum of at most
            # H * W terms of |value| <= scale in total, so its error is below
            # (H + W + M * N) * eps * scale (sequential sums); the bounds add up to
            # M * N tile sums. Pruning keeps candidates within this margin.
            scale = max(1.0, float(np.abs(self.a).sum()), float(np.abs(self.b).sum()))
            self.tol = (8 * m * n * (sum(image_a.shape) + m * n + 4)
                        * np.finfo(float).eps * scale)
        self._maps_b = {}
        self.blocks_b = window_view(self.b, block)
        #: the blocks of A being searched, (K, M, N) (see :meth:`for_origins`)
        self.blocks_a = None

    def for_origins(self, org):
        """This arithmetic (integral images and tile maps shared) for the blocks at ``org``."""
        out = object.__new__(_Arithmetic)     # a shallow copy (copy.copy is slower)
        out.__dict__.update(self.__dict__)
        out.blocks_a = window_view(self.a, self.block)[org[:, 0], org[:, 1]]
        return out

    def tile_map_b(self, h, w):
        """Tile sums of B for tiles of ``h x w`` at every position (computed once)."""
        if self.tables_b is not None:
            return self.tables_b.tile_map(h, w)
        key = (h, w)
        if key not in self._maps_b:
            self._maps_b[key] = _box_sums(self.ib, h, w)
        return self._maps_b[key]

    def padded_tile_map_b(self, h, w, pad):
        """:meth:`tile_map_b` padded with zeros: ``pad = ((top, bottom), (left, right))``."""
        if self.tables_b is not None:
            return self.tables_b.padded_tile_map(h, w, pad)
        key = (h, w, pad)
        if key not in self._maps_b:
            self._maps_b[key] = _padded(self.tile_map_b(h, w), pad)
        return self._maps_b[key]

    def exact(self, kk, rows, cols):
        """Exact SAD of block ``kk`` of A against B at (rows, cols); same sums as "full"."""
        m, n = self.block
        out = np.empty(len(kk), self.sad_dtype)
        step = max(1, _CACHE_ELEMENTS // (m * n))
        small = self.integer and self.sad_dtype is not np.int64
        for s in range(0, len(kk), step):
            sl = slice(s, s + step)
            k = kk[sl]
            if small:
                # uint8 pixels: cv2.absdiff gives |a - b| exactly, and cv2.reduce adds each
                # block's M * N differences in int32 (at most 255 * M * N < 2**31: exact)
                pix_b = self.blocks_b[rows[sl], cols[sl]].reshape(len(k), m * n)
                pix_a = self.blocks_a.take(k, axis=0).reshape(len(k), m * n)
                diff = cv2.absdiff(pix_b, pix_a)
                out[sl] = cv2.reduce(diff, 1, cv2.REDUCE_SUM, dtype=cv2.CV_32S)[:, 0]
                continue
            if self.integer:     # blocks too large for int32 sums: int64 throughout
                diff = (self.blocks_b[rows[sl], cols[sl]].astype(np.int64)
                        - self.blocks_a[k].astype(np.int64))
            else:
                diff = self.blocks_b[rows[sl], cols[sl]] - self.blocks_a[k]
            np.abs(diff, out=diff)
            diff.reshape(len(k), m * n).sum(axis=1, dtype=self.sad_dtype, out=out[sl])
        return out
