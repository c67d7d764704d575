"""Compiled (numba) kernels of the synthetic images (`ballcatch.sim.synthetic`).

* **Sensor noise of a region.** The noise of a frame is one byte per channel value, in raster
  order, of the frame's stretch of a numpy ``PCG64`` stream (``random_raw``, little-endian bytes
  of each 64-bit word), mapped through the quantile tables. `add_region_noise` steps the PCG64
  state itself (128-bit arithmetic in two 64-bit halves) and jumps over the bytes of the
  frame's other columns, so a window of the frame gets exactly the bytes the whole frame would
  have given it, without drawing the rest.
* **The ball's rays.** `sphere_hits`, `sphere_rays` and `sphere_layer` intersect pixel rays
  with the sphere and shade the hits with the same floating-point operations, in the same
  order, as the numpy reference (`SyntheticImager._sphere_cast`), so the images are bit for
  bit those of the reference; only the specular power is left to numpy (its ``power`` may use
  other instructions, AVX-512 ones, than the C library's ``pow``). No fast-math: no reordering
  and no fused multiply-adds; the shading loop is branch-free so that it vectorises.
* **The blur kernel and the compositing**: `line_kernel_splat` (np.add.at's order) and
  `composite` (in float32, as numpy computes it).

Compiled on first use and cached on disk (``cache=True``).
"""

from __future__ import annotations

import numba
import numpy as np
from llvmlite import ir
from numba import types
from numba.extending import intrinsic

#: numpy's PCG64 multiplier (PCG_DEFAULT_MULTIPLIER_128).
PCG64_MULTIPLIER = 0x2360ED051FC65DA44385DF649FCCF645
_MASK64 = (1 << 64) - 1
_MASK128 = (1 << 128) - 1


def pcg64_jump_map(inc: int, steps: int) -> tuple[int, int]:
    """(multiplier, increment) of ``steps`` PCG64 steps (64-bit outputs) of the stream with
    increment ``inc``: the state goes to ``(multiplier * state + increment) mod 2**128``."""
    acc_mult, acc_plus = 1, 0
    mult, plus = PCG64_MULTIPLIER, inc
    while steps > 0:
        if steps & 1:
            acc_mult = (acc_mult * mult) & _MASK128
            acc_plus = (acc_plus * mult + plus) & _MASK128
        plus = ((mult + 1) * plus) & _MASK128
        mult = (mult * mult) & _MASK128
        steps >>= 1
    return acc_mult, acc_plus


def halves(x: int) -> tuple[np.uint64, np.uint64]:
    """A 128-bit integer as its (high, low) 64-bit halves."""
    return np.uint64(x >> 64), np.uint64(x & _MASK64)


_M_HI, _M_LO = halves(PCG64_MULTIPLIER)
_U32 = np.uint64(0xFFFFFFFF)
_S32 = np.uint64(32)
_ONE = np.uint64(1)
_ZERO = np.uint64(0)


@intrinsic
def _mulhi(typingctx, a, b):
    """High 64 bits of the 128-bit product of two uint64 (one machine multiply)."""
    sig = types.uint64(types.uint64, types.uint64)

    def codegen(context, builder, signature, args):
        i128 = ir.IntType(128)
        product = builder.mul(builder.zext(args[0], i128), builder.zext(args[1], i128))
        return builder.trunc(builder.lshr(product, ir.Constant(i128, 64)), ir.IntType(64))

    return sig, codegen


@numba.njit(cache=True, inline="always")
def _mul128(a_hi, a_lo, b_hi, b_lo):
    return _mulhi(a_lo, b_lo) + a_lo * b_hi + a_hi * b_lo, a_lo * b_lo


@numba.njit(cache=True, inline="always")
def _add128(a_hi, a_lo, b_hi, b_lo):
    lo = a_lo + b_lo
    carry = _ONE if lo < a_lo else _ZERO
    return a_hi + b_hi + carry, lo


@numba.njit(cache=True)
def _advance(s_hi, s_lo, i_hi, i_lo, steps):
    """The state ``steps`` (int64 >= 0) steps on (PCG's logarithmic jump)."""
    am_hi, am_lo, ap_hi, ap_lo = _ZERO, _ONE, _ZERO, _ZERO
    m_hi, m_lo, p_hi, p_lo = _M_HI, _M_LO, i_hi, i_lo
    while steps > 0:
        if steps & 1:
            am_hi, am_lo = _mul128(am_hi, am_lo, m_hi, m_lo)
            t_hi, t_lo = _mul128(ap_hi, ap_lo, m_hi, m_lo)
            ap_hi, ap_lo = _add128(t_hi, t_lo, p_hi, p_lo)
        q_hi, q_lo = _add128(m_hi, m_lo, _ZERO, _ONE)
        p_hi, p_lo = _mul128(q_hi, q_lo, p_hi, p_lo)
        m_hi, m_lo = _mul128(m_hi, m_lo, m_hi, m_lo)
        steps >>= 1
    t_hi, t_lo = _mul128(am_hi, am_lo, s_hi, s_lo)
    return _add128(t_hi, t_lo, ap_hi, ap_lo)


@numba.njit(cache=True, inline="always")
def _next(s_hi, s_lo, i_hi, i_lo):
    """One PCG64 step: the new state and its XSL-RR output."""
    t_hi, t_lo = _mul128(s_hi, s_lo, _M_HI, _M_LO)
    s_hi, s_lo = _add128(t_hi, t_lo, i_hi, i_lo)
    x = s_hi ^ s_lo
    rot = s_hi >> np.uint64(58)
    out = (x >> rot) | (x << ((np.uint64(64) - rot) & np.uint64(63)))
    return s_hi, s_lo, out


@numba.njit(cache=True)
def pcg64_words(s_hi, s_lo, i_hi, i_lo, n):
    """The first ``n`` outputs of the stream at state (s_hi, s_lo) with increment (i_hi,
    i_lo): numpy's ``PCG64.random_raw(n)`` (for the tests)."""
    out = np.empty(n, np.uint64)
    for k in range(n):
        s_hi, s_lo, out[k] = _next(s_hi, s_lo, i_hi, i_lo)
    return out


def noise_table(positive: np.ndarray, negative: np.ndarray) -> np.ndarray:
    """(256, 256) uint8: grey level v with the noise of byte u, ``table[v, u]``: v plus
    ``positive[u]`` then minus ``negative[u]``, saturated (cv2.add, then cv2.subtract)."""
    v = np.arange(256)[:, None]
    added = np.minimum(v + positive[None, :].astype(int), 255)
    return np.maximum(added - negative[None, :].astype(int), 0).astype(np.uint8)


@numba.njit(cache=True)
def add_region_noise(region, x0, y0, frame_width, s_hi, s_lo, i_hi, i_lo, table):
    """Add the sensor noise to ``region`` (h, w, c) uint8 (C-contiguous), in place: the pixels
    from (x0, y0) of a frame ``frame_width`` px wide whose noise bytes start at PCG64 state
    (s_hi, s_lo); a value v with noise byte u becomes ``table[v, u]`` (`noise_table`)."""
    h, w, channels = region.shape
    row_bytes = w * channels
    rows = region.reshape(h, row_bytes)
    flat = table.reshape(-1)
    words = np.empty(row_bytes // 8 + 2, np.uint64)
    noise = words.view(np.uint8)
    position = 0  # outputs drawn so far
    word = np.uint64(0)
    for r in range(h):
        start = ((y0 + r) * frame_width + x0) * channels
        first, last = start // 8, (start + row_bytes - 1) // 8
        drawn = 0  # of the row's words
        if first < position:  # the row begins in the previous row's last word
            words[0] = word
            drawn = 1
        else:
            s_hi, s_lo = _advance(s_hi, s_lo, i_hi, i_lo, first - position)
        for k in range(drawn, last - first + 1):
            s_hi, s_lo, word = _next(s_hi, s_lo, i_hi, i_lo)
            words[k] = word
        position = last + 1
        skip = start - 8 * first
        row = rows[r]
        for j in range(row_bytes):
            row[j] = flat[(np.intp(row[j]) << 8) | np.intp(noise[skip + j])]


@numba.njit(cache=True, inline="always")
def _ray(u, v, kinv):
    """Normalised camera coordinates (x, y) of the pixel point (u, v): `_Rays.at` without
    distortion, ``kinv`` = (K^-1[0, 0], K^-1[0, 1], K^-1[0, 2], K^-1[1, 1], K^-1[1, 2])."""
    return kinv[0] * u + kinv[1] * v + kinv[2], kinv[3] * v + kinv[4]


@numba.njit(cache=True)
def sphere_hits(x0, y0, h, w, kinv, c, q):
    """The pixels (h, w) of the box from (x0, y0) whose centre's ray hits the sphere at ``c``
    (camera frame; ``q`` = c.c - r^2, `SyntheticImager._cast`'s test), uint8 0/1, and the band
    along its outline (uint8 0/1): where the 3 x 3 dilation and erosion of the hits differ
    (cv2.dilate and cv2.erode: the neighbours inside the box); and whether any pixel is
    hit."""
    mask = np.zeros((h, w), np.uint8)
    any_hit = False
    for i in range(h):
        for j in range(w):
            x, y = _ray(np.float64(x0 + j), np.float64(y0 + i), kinv)
            a = x * x + y * y + 1.0
            b = x * c[0] + y * c[1] + c[2]
            disc = b * b - a * q
            if disc >= 0.0 and b > 0.0:
                mask[i, j] = 1
                any_hit = True
    band = np.zeros((h, w), np.uint8)
    if not any_hit:
        return mask, band, False
    low, high = _min_max3(mask)
    for i in range(h):
        for j in range(w):
            band[i, j] = low[i, j] != high[i, j]
    return mask, band, True


@numba.njit(cache=True)
def _min_max3(a):
    """The minimum and the maximum (h, w) of each element's 3 x 3 neighbourhood inside ``a``
    (h, w) (cv2.erode and cv2.dilate with their default border), by rows then columns."""
    h, w = a.shape
    row_low, row_high = np.empty_like(a), np.empty_like(a)
    for i in range(h):
        for j in range(w):
            j0, j1 = max(j - 1, 0), min(j + 1, w - 1)
            row_low[i, j] = min(a[i, j0], min(a[i, j], a[i, j1]))
            row_high[i, j] = max(a[i, j0], max(a[i, j], a[i, j1]))
    low, high = np.empty_like(a), np.empty_like(a)
    for i in range(h):
        i0, i1 = max(i - 1, 0), min(i + 1, h - 1)
        for j in range(w):
            low[i, j] = min(row_low[i0, j], min(row_low[i, j], row_low[i1, j]))
            high[i, j] = max(row_high[i0, j], max(row_high[i, j], row_high[i1, j]))
    return low, high


@numba.njit(cache=True)
def sphere_rays(mask, band, x0, y0, kinv, sub, c, q, r, light, ambient, headlight, diffuse_light):
    """The rays `SyntheticImager._sphere` casts, pixel by pixel in raster order: one through
    the centre of a pixel hit off the band, ``sub.size**2`` through a band pixel (row offsets
    outer, column offsets inner). Returns, per ray, whether it hits the sphere and its diffuse
    factor (0 for a miss), and the n.h of the hits in their order, exactly as
    `SyntheticImager._cast` computes them."""
    h, w = mask.shape
    s = sub.size
    n = 0
    for i in range(h):
        for j in range(w):
            if band[i, j]:
                n += s * s
            elif mask[i, j]:
                n += 1
    us, vs = np.empty(n), np.empty(n)
    k = 0
    for i in range(h):
        for j in range(w):
            u, v = np.float64(x0 + j), np.float64(y0 + i)
            if band[i, j]:
                for a in range(s):
                    for b in range(s):
                        us[k], vs[k] = u + sub[b], v + sub[a]
                        k += 1
            elif mask[i, j]:
                us[k], vs[k] = u, v
                k += 1
    hit = np.empty(n, np.bool_)
    diffuse, n_dot_h = np.empty(n), np.empty(n)
    _shade(us, vs, kinv, c, q, r, light, ambient, headlight, diffuse_light, hit, diffuse, n_dot_h)
    m = 0
    for k in range(n):  # the hits' n.h, in order
        if hit[k]:
            n_dot_h[m] = n_dot_h[k]
            m += 1
    return hit, diffuse, n_dot_h[:m]


@numba.njit(cache=True, error_model="numpy")
def _shade(us, vs, kinv, c, q, r, light, ambient, headlight, diffuse_light, hit, diffuse, n_dot_h):
    """`SyntheticImager._cast` of the rays through the pixel points (us, vs), branch-free so
    that it vectorises: misses get 0."""
    k00, k01, k02, k11, k12 = kinv[0], kinv[1], kinv[2], kinv[3], kinv[4]
    c0, c1, c2 = c[0], c[1], c[2]
    lx, ly, lz = light[0], light[1], light[2]
    for k in range(us.size):
        x = k00 * us[k] + k01 * vs[k] + k02
        y = k11 * vs[k] + k12
        a = x * x + y * y + 1.0
        b = x * c0 + y * c1 + c2
        disc = b * b - a * q
        ok = (disc >= 0.0) & (b > 0.0)
        t = (b - np.sqrt(disc if disc >= 0.0 else 0.0)) / a
        nx, ny, nz = (t * x - c0) / r, (t * y - c1) / r, (t - c2) / r
        d = nx * lx + ny * ly + nz * lz
        m_head = -nz if -nz >= 0.0 else 0.0  # np.maximum(-nz, 0.0)
        m_light = d if d >= 0.0 else 0.0
        lit = ambient + headlight * m_head + diffuse_light * m_light
        inv = 1.0 / np.sqrt(a)
        hx, hy, hz = lx - x * inv, ly - y * inv, lz - inv
        nh = (nx * hx + ny * hy + nz * hz) / np.sqrt(hx * hx + hy * hy + hz * hz)
        hit[k] = ok
        diffuse[k] = lit if ok else 0.0
        n_dot_h[k] = nh if ok else 0.0


@numba.njit(cache=True)
def sphere_layer(mask, band, hit, diffuse, specular, albedo, n_sub, pad_x, pad_y):
    """The layer of the rays of `sphere_rays` with the specular terms ``specular`` of their
    hits (in order; empty: none), (h + 2 pad_y, w + 2 pad_x, 4) float32: coverage, then
    premultiplied colour, of the box's pixels, zero in the margin; and whether any pixel is
    covered. A pixel hit off the
    band is covered with its ray's colour, a band pixel by the share of its rays that hit,
    with their mean colour (each colour min(diffuse albedo + specular, 1), summed in order)."""
    h, w = mask.shape
    layer = np.zeros((h + 2 * pad_y, w + 2 * pad_x, 4), np.float32)
    covered = False
    shiny = specular.size > 0
    k = m = 0  # the ray, the hit
    for i in range(h):
        for j in range(w):
            y, x = pad_y + i, pad_x + j
            if band[i, j]:
                count = 0
                s0 = s1 = s2 = 0.0
                for e in range(n_sub):
                    if hit[k + e]:
                        count += 1
                        d, p = diffuse[k + e], specular[m] if shiny else 0.0
                        m += 1
                        s0 += min(d * albedo[0] + p, 1.0)
                        s1 += min(d * albedo[1] + p, 1.0)
                        s2 += min(d * albedo[2] + p, 1.0)
                layer[y, x, 0] = count / n_sub
                layer[y, x, 1] = s0 / n_sub
                layer[y, x, 2] = s1 / n_sub
                layer[y, x, 3] = s2 / n_sub
                covered = covered or count > 0
                k += n_sub
            elif mask[i, j]:  # its ray hits
                d, p = diffuse[k], specular[m] if shiny else 0.0
                m += 1
                layer[y, x, 0] = 1.0
                layer[y, x, 1] = min(d * albedo[0] + p, 1.0)
                layer[y, x, 2] = min(d * albedo[1] + p, 1.0)
                layer[y, x, 3] = min(d * albedo[2] + p, 1.0)
                covered = True
                k += 1
    return layer, covered


@numba.njit(cache=True, error_model="numpy")
def line_kernel_splat(dx, dy, kx, ky, n):
    """The unnormalised (2 ky + 1, 2 kx + 1) kernel of `ballcatch.sim.synthetic._line_kernel`:
    ``n`` points from -travel/2 to travel/2 (np.linspace's), each splatted bilinearly, the four
    corner passes in turn and the points in order within each (np.add.at's order)."""
    kernel = np.zeros((2 * ky + 1, 2 * kx + 1))
    step = 1.0 / (n - 1)
    for oy in range(2):
        for ox in range(2):
            for i in range(n):
                s = np.float64(i) * step + -0.5 if i < n - 1 else 0.5
                x, y = kx + s * dx, ky + s * dy
                ix, iy = np.floor(x), np.floor(y)
                fx, fy = x - ix, y - iy
                wy = 1.0 - fy if oy == 0 else fy
                wx = 1.0 - fx if ox == 0 else fx
                kernel[int(iy) + oy, int(ix) + ox] += wx * wy
    return kernel


@numba.njit(cache=True)
def composite(under, coverage, premultiplied):
    """The ball's layer over the pixels ``under`` (h, w, 3) uint8: each value
    rint(under (1 - coverage) + 255 premultiplied), clipped to 0..255, in float32 as numpy
    computes it."""
    h, w, channels = under.shape
    out = np.empty((h, w, channels), np.uint8)
    one, full = np.float32(1.0), np.float32(255.0)
    for i in range(h):
        for j in range(w):
            keep = one - coverage[i, j]
            for ch in range(channels):
                value = np.float32(under[i, j, ch]) * keep + premultiplied[i, j, ch] * full
                value = np.rint(value)
                out[i, j, ch] = np.uint8(min(max(value, np.float32(0.0)), full))
    return out
