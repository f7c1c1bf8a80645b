"""The per-sample sums of the transport as small dense matrices.

Sample q has K_q radiance entries Y[i, q] that lookups read (targets) and
P_q incident pairs (the active pairs that gather light through a hit, or
the sky pairs that see the environment). One bounce's specular part at q
is the (K_q × P_q) matrix of ks·lobe(d_j → −d_i) times the incident light
of its pairs; a gather toward views is the (V × P_q) matrix of
ks·lobe(d_j → v); the Lambert part is the plain sum over the pairs.
Samples are bucketed by (K_q, P_q) rounded up to multiples of 16, and each
bucket is one batched matrix product over all channels (RGB of several
lights at once): the exact quadrature over the direction set, without one
product per (combination, channel).
"""

from __future__ import annotations

from typing import Optional

import numpy as np

from ..core.microbrdf import MicroBRDF, lobe_from_cosines
from .lookup import LookupTable, csr

#: Lobe matrices are kept for later lights and bounces when they fit in this many bytes.
LOBE_CACHE_BYTES = 512 * 2**20

#: Matrix entries computed or multiplied per chunk of a bucket (bounds the temporaries).
CHUNK_ENTRIES = 1 << 21

#: Padding of the block sizes, so that few bucket shapes serve all samples.
BLOCK_ROUND = 16


def padded_rows(order: np.ndarray, offsets: np.ndarray, counts: np.ndarray, width: int, pad: int) -> np.ndarray:
    """Ragged groups of positions as a padded table.

    Parameters
    ----------
    order : (P,) int
        Positions grouped by row (e.g. from :func:`precompute.transport.lookup.csr`).
    offsets, counts : (n,) int
        Row r is ``order[offsets[r] : offsets[r] + counts[r]]``.
    width : int
        Columns (≥ every count).
    pad : int
        Value of the unused cells.

    Returns
    -------
    (n, width) int64
    """
    n = len(offsets)
    out = np.full((n, width), pad, np.int64)
    total = int(counts.sum())
    if total:
        row = np.repeat(np.arange(n), counts)
        col = np.arange(total) - np.repeat(np.cumsum(counts) - counts, counts)
        out[row, col] = order[offsets[row] + col]
    return out


class SampleBlocks:
    """Per-sample dense blocks of one set of incident pairs of a :class:`LookupTable`.

    Parameters
    ----------
    table : LookupTable
    brdf : MicroBRDF
        Flat, per sample.
    pairs : (P,) int, optional
        Flat indices i·T + p of the incident pairs (default ``table.pairs``,
        the active ones; ``table.sky`` for the environment).
    cache_bytes : int
        Lobe matrices are kept when they fit, else rebuilt per use.
    """

    def __init__(self, table: LookupTable, brdf: MicroBRDF, pairs: Optional[np.ndarray] = None, *,
                 cache_bytes: int = LOBE_CACHE_BYTES):
        t = table
        self.table = t
        self.brdf = brdf
        nt = t.n_texels
        self.flat = t.pairs if pairs is None else np.asarray(pairs, dtype=np.int64)
        self.texel = self.flat % nt
        self.dir = self.flat // nt
        self.n_pairs = m = len(self.flat)
        t_order, t_off = csr(t.target_texel, nt)
        i_order, i_off = csr(self.texel, nt)
        t_cnt, i_cnt = np.diff(t_off), np.diff(i_off)
        #: The pairs sorted by sample, the samples that have pairs and where theirs begin (for sums).
        self.by_texel, self.has_pairs = i_order, np.flatnonzero(i_cnt)
        self.first_pair = i_off[:-1][self.has_pairs]
        kp = (t_cnt + BLOCK_ROUND - 1) // BLOCK_ROUND * BLOCK_ROUND
        mp = (i_cnt + BLOCK_ROUND - 1) // BLOCK_ROUND * BLOCK_ROUND
        has = i_cnt > 0
        key = kp.astype(np.int64) * (int(mp.max()) + 1 if nt else 1) + mp
        self.buckets = []
        total = 0
        for k in np.unique(key[has]):
            qs = np.flatnonzero(has & (key == k))
            kk, mm = int(kp[qs[0]]), int(mp[qs[0]])
            self.buckets.append({
                "texels": qs, "targets": padded_rows(t_order, t_off[qs], t_cnt[qs], kk, -1),
                "pairs": padded_rows(i_order, i_off[qs], i_cnt[qs], mm, m), "lobe": None,
            })
            total += len(qs) * kk * mm
        self.keep = brdf.has_specular and total * 4 <= int(cache_bytes)
        self.d = t.directions.astype(np.float32)
        self._views = None

    # ------------------------------------------------------------ helpers
    def _pad(self, z: np.ndarray) -> np.ndarray:
        """z (P,C) with a zero row appended: the padding cells of the pair tables read it."""
        return np.concatenate([z, np.zeros((1, z.shape[1]), z.dtype)])

    def _dirs(self, dir_idx: np.ndarray, texel: np.ndarray) -> np.ndarray:
        """Direction d_i as seen at the sample (its local frame on a curved base), float32 (...,3)."""
        ld = self.table.local_directions
        if ld is not None:
            return ld[dir_idx, texel]
        return self.d[dir_idx]

    @staticmethod
    def _rows(bk: dict, per_row: int):
        """Slices of a bucket's samples with at most ~:data:`CHUNK_ENTRIES` entries each."""
        n = len(bk["texels"])
        step = max(1, CHUNK_ENTRIES // max(1, per_row))
        for a in range(0, n, step):
            yield slice(a, min(n, a + step))

    def _lobe(self, bk: dict, rows: slice) -> np.ndarray:
        """(nb, Kp, Pp) float32 ks·lobe(d_j → −d_i) of some samples of a bucket (zero in the padding)."""
        if bk["lobe"] is not None:
            return bk["lobe"][rows]
        t, b = self.table, self.brdf
        qs, tidx, iidx = bk["texels"][rows], bk["targets"][rows], bk["pairs"][rows]
        n = t.normals[qs]  # (nb,3)
        d_out = -self._dirs(t.target_dir[np.maximum(tidx, 0)], qs[:, None])  # (nb,Kp,3)
        d_in = self._dirs(self.dir[np.minimum(iidx, self.n_pairs - 1)], qs[:, None])  # (nb,Pp,3)
        cos_out = np.einsum("bkc,bc->bk", d_out, n)[:, :, None]
        cos_in = np.einsum("bmc,bc->bm", d_in, n)[:, None, :]
        dot = np.einsum("bkc,bmc->bkm", d_out, d_in)
        lobe = lobe_from_cosines(cos_in, cos_out, dot, b.exponent[qs][:, None, None], b.blinn[qs][:, None, None])
        lobe *= b.specular[qs][:, None, None]
        lobe[(tidx < 0)[:, :, None] | (iidx >= self.n_pairs)[:, None, :]] = 0.0
        return lobe

    def _bucket_lobe(self, bk: dict) -> None:
        """Compute and keep a whole bucket's lobe matrices (when they fit the cache)."""
        if not self.keep or bk["lobe"] is not None:
            return
        kk, mm = bk["targets"].shape[1], bk["pairs"].shape[1]
        full = np.empty((len(bk["texels"]), kk, mm), np.float32)
        for rows in self._rows(bk, kk * mm):
            full[rows] = self._lobe(bk, rows)
        bk["lobe"] = full

    # ------------------------------------------------------------ sums
    def pair_sum(self, z: np.ndarray) -> np.ndarray:
        """Σ over the incident pairs of each sample: z (P,C) → (T,C) float32."""
        out = np.zeros((self.table.n_texels, z.shape[1]), np.float32)
        if self.n_pairs:
            out[self.has_pairs] = np.add.reduceat(z[self.by_texel], self.first_pair, axis=0)
        return out

    def scatter(self, z: np.ndarray) -> np.ndarray:
        """Specular part of one bounce: incident light z (P,C) → radiance at the targets (K,C) float32."""
        out = np.zeros((len(self.table.targets), z.shape[1]), np.float32)
        zp = self._pad(z)
        for bk in self.buckets:
            self._bucket_lobe(bk)
            kk, mm = bk["targets"].shape[1], bk["pairs"].shape[1]
            for rows in self._rows(bk, kk * mm):
                yb = np.matmul(self._lobe(bk, rows), zp[bk["pairs"][rows]])  # (nb,Kp,C)
                tg = bk["targets"][rows]
                valid = tg >= 0
                out[tg[valid]] = yb[valid]
        return out

    def view_lobes(self, views: np.ndarray) -> np.ndarray:
        """(V, P+1) float32 ks·lobe(d_j → v) of every incident pair toward each view (0 in the pad column).

        The lobes of the last views asked for are kept (the gathers of
        every bounce and light share them).
        """
        key = views.tobytes()
        if self._views is None or self._views[0] != key:
            t, b = self.table, self.brdf
            texel = self.texel
            dd = self._dirs(self.dir, texel)
            cos_in = t.cosines.reshape(-1)[self.flat]
            w = np.zeros((len(views), self.n_pairs + 1), np.float32)
            for j, v in enumerate(views):
                ndo = (t.normals @ v)[texel]
                w[j, :-1] = lobe_from_cosines(cos_in, ndo, dd @ v, b.exponent[texel], b.blinn[texel]) \
                    * b.specular[texel]
            self._views = (key, w)
        return self._views[1]

    def gather(self, z: np.ndarray, views: np.ndarray) -> np.ndarray:
        """Specular part of the gathers toward ``views`` (V,3) float32: z (P,C) → (T,V,C) float32."""
        w = self.view_lobes(views)
        out = np.zeros((self.table.n_texels, len(views), z.shape[1]), np.float32)
        zp = self._pad(z)
        for bk in self.buckets:
            mm = bk["pairs"].shape[1]
            for rows in self._rows(bk, mm * max(len(views), z.shape[1])):
                pr = bk["pairs"][rows]
                wb = w[:, pr].transpose(1, 0, 2)  # (nb,V,Pp)
                out[bk["texels"][rows]] = np.matmul(wb, zp[pr])
        return out
