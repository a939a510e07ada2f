"""The detector's sub-pixel corners from a marker's edges, compiled: :func:`edge_corners`, :func:`band_width`,
:func:`shift_edges`, and :func:`refine` (the three in one call, as the detector makes it).

The corners OpenCV returns come from a polygon fit of a thresholded contour, a pixel or more off under blur;
the detector (:meth:`onboard.vision.detector.PadDetector._refine`) measures them again from the grey levels:

1. **edges** (:func:`edge_corners`): each of the marker's four outer sides is sampled across its outward normal
   (dark border to bright surround) at up to :data:`MAX_ALONG` places between 15 % and 85 % of its length, three
   samples per pixel over ``reach`` = 0.45 cell (1.5 .. 6 px) each way; a profile's edge lies where it first
   reaches half-way between its two darkest-side and two brightest-side samples (a symmetric blur does not
   move that point). A profile counts where that contrast exceeds :data:`MIN_CONTRAST` grey levels; each side
   needs :data:`MIN_PROFILES`. One robust line per side (:func:`_fit_line`), the corners where adjacent lines
   meet. Declined (False): a side shorter than 12 px on average, a sample outside the image, a side with too
   few profiles, (nearly) parallel adjacent lines, a corner more than half a cell plus a pixel from where it
   was (the fit wandered off), or anything not finite;
2. **the black border's width** (:func:`band_width`), measured where a white data cell lies behind the border
   (the places the caller lists): a profile along the inward normal from 0.6 cell outside to 1.7 cells inside,
   three samples per pixel, crosses white-black-white; the crossings of half-way between its darkest sample and
   its bright ends give the band's width. Gamma, exposure and blur move both crossings away from the black by
   the same ``d``, and every outer edge by ``d`` too: the caller turns the median width into ``d`` and moves
   the edges in by it (:func:`shift_edges`). Each width is taken less the band's width at its place without
   blur (one cell inward by the quad's homography, :func:`_local_cell`) plus the quad's mean cell: close up,
   perspective makes the near sides' cells several pixels wider than the far sides' (at 0.2 m, 79 against
   88 px), and a median over the sides that happen to have white cells behind their border read that as
   black growth (a range 0.7 % short). A side counts only where all its profiles lie in the image;
   a width counts between 0.4 and 1.6 cells, and three are needed (NaN otherwise).

The line fit is a Huber M-estimate of the total-least-squares line, as ``cv2.fitLine(points, DIST_HUBER, 0,
0.01, 0.01)`` makes it: weights 1 for a point within :data:`HUBER_C` = 1.345 px of the line (OpenCV's constant
for param 0, in pixels: no scale estimate) and ``C / r`` beyond, the weighted centroid and principal axis
refitted until the direction turns by less than :data:`FIT_TURN_RAD` and the centroid moves by less than
:data:`FIT_MOVE_PX` (both far tighter than OpenCV's 0.01 rad and 0.01 px), at most :data:`FIT_ITERATIONS`
reweightings. It starts from the plain least-squares line of all points. OpenCV instead starts 20 times from
random ten-point subsets, stops each run at its coarse tolerances and keeps, of every line visited, the one of
least summed distance, which is neither the least-squares nor the Huber line: on edge points with 0.15 px of
noise the two lines agree within that noise (a few hundredths of a pixel), and with two points in 22 four
pixels off OpenCV's pick lies about 0.1 px nearer the plain-L1 line than the Huber minimum found here
(tests/test_edges.py). On the rendered frames the corners are as good as before (the same test).

Samples are exact bilinear interpolations of the ``uint8`` image in double precision; ``cv2.remap(INTER_LINEAR)``,
which the numpy version used, quantises the weights to 1/32 of a pixel: the compiled profiles are the more
exact. With the line fit's difference, the corners moved from the numpy version's by a few hundredths of a
pixel (at most 0.2 px, over 124 markers on rendered frames from 0.3 to 30 m).

The kernels allocate nothing (:func:`onboard.flight.jit.kernel`): the caller holds a ``work`` array of
:func:`work_size` floats per image size and reuses it; a ``work`` too small declines rather than writes past it.
The image must be C-contiguous (the kernels read it as one run of rows; ``np.ascontiguousarray`` costs nothing
where it already is).
"""

from __future__ import annotations

import math

import numpy as np

from onboard.flight.jit import kernel

#: least mean side (px) of a quad whose edges are measured
MIN_SIDE_PX = 12.0
#: least contrast (grey levels) of a profile across an edge or the border band
MIN_CONTRAST = 20.0
#: least profiles per side for its line
MIN_PROFILES = 5
#: most profiles along a side
MAX_ALONG = 24
#: the Huber weight's corner (px), OpenCV's for DIST_HUBER with param 0
HUBER_C = 1.345
#: the line fit stops when a reweighting turns the line by less than this (rad, as the sine) and moves its
#: centroid by less than this (px), or after this many reweightings
FIT_TURN_RAD = 1e-7
FIT_MOVE_PX = 1e-5
FIT_ITERATIONS = 10
#: the band's widths counted (cells) and how many are needed
BAND_MIN_CELLS, BAND_MAX_CELLS, BAND_MIN_WIDTHS = 0.4, 1.6, 3

# work layout: 4 sides x (start x, y, direction x, y, outward normal x, y); 4 lines x (dir x, y, point x, y);
# MAX_ALONG line weights; 4 x MAX_ALONG edge points (x, y); then the band's widths and a profile
_SIDES = 0
_LINES = 24
_WEIGHTS = 40
_POINTS = _WEIGHTS + MAX_ALONG
_REST = _POINTS + 4 * MAX_ALONG * 2
_EDGE_PROFILE_MAX = 37  # samples of an edge profile: int(2 * 6 px * 3) + 1


def work_size(width: int, height: int, max_band_profiles: int) -> int:
    """Floats of ``work`` the kernels need for a ``width`` x ``height`` image and a marker with at most
    ``max_band_profiles`` band profiles (a profile inside the image has at most 3 samples per pixel of its
    diagonal)."""
    return _REST + int(max_band_profiles) + max(int(3.0 * math.hypot(width, height)) + 8, _EDGE_PROFILE_MAX)


def as_quad(quad) -> np.ndarray:
    """A marker's quad as the kernels take it: (4, 2) float64 (a copy only where the type differs)."""
    return np.asarray(quad, dtype=np.float64).reshape(4, 2)


@kernel
def _sample(flat, w, h, x, y):
    """The image (``flat``: its rows one after another, ``w`` x ``h``, both >= 2) at (x, y) by bilinear
    interpolation; 0 <= x <= w - 1, 0 <= y <= h - 1."""
    x0 = min(int(x), w - 2)
    y0 = min(int(y), h - 2)
    fx = x - x0
    fy = y - y0
    i = y0 * w + x0
    p00 = float(flat[i])
    p01 = float(flat[i + 1])
    p10 = float(flat[i + w])
    p11 = float(flat[i + w + 1])
    top = p00 + fx * (p01 - p00)
    bottom = p10 + fx * (p11 - p10)
    return top + fy * (bottom - top)


@kernel
def _inside(image, x, y):
    h, w = image.shape
    return x >= 0.0 and y >= 0.0 and x <= w - 1.0 and y <= h - 1.0


@kernel
def _sides(quad, S):
    """Side i from corner i to corner i + 1 into ``S`` (4 x 6: start, direction (the side's vector), outward
    unit normal); returns the mean side length, NaN where a corner is not finite or a side has no length."""
    cx = 0.25 * (quad[0, 0] + quad[1, 0] + quad[2, 0] + quad[3, 0])
    cy = 0.25 * (quad[0, 1] + quad[1, 1] + quad[2, 1] + quad[3, 1])
    total = 0.0
    for i in range(4):
        j = (i + 1) % 4
        ax, ay = quad[i, 0], quad[i, 1]
        dx, dy = quad[j, 0] - ax, quad[j, 1] - ay
        length = math.sqrt(dx * dx + dy * dy)
        if not (length > 0.0 and math.isfinite(length) and math.isfinite(ax) and math.isfinite(ay)):
            return np.nan
        nx, ny = -dy / length, dx / length
        if not nx * (ax + 0.5 * dx - cx) + ny * (ay + 0.5 * dy - cy) > 0.0:
            nx, ny = -nx, -ny
        S[i, 0], S[i, 1], S[i, 2], S[i, 3], S[i, 4], S[i, 5] = ax, ay, dx, dy, nx, ny
        total += length
    return 0.25 * total


@kernel
def _tls(P, w, count, line):
    """The weighted total-least-squares line of points ``P[k]`` (weights ``w[k]``, k < count) into ``line``:
    unit direction and the weighted centroid; False where the weights sum to nothing."""
    sw = 0.0
    mx = 0.0
    my = 0.0
    for k in range(count):
        sw += w[k]
        mx += w[k] * P[k, 0]
        my += w[k] * P[k, 1]
    if not sw > 0.0:
        return False
    mx /= sw
    my /= sw
    sxx = 0.0
    syy = 0.0
    sxy = 0.0
    for k in range(count):
        ex, ey = P[k, 0] - mx, P[k, 1] - my
        sxx += w[k] * ex * ex
        syy += w[k] * ey * ey
        sxy += w[k] * ex * ey
    angle = 0.5 * math.atan2(2.0 * sxy, sxx - syy)
    line[0], line[1], line[2], line[3] = math.cos(angle), math.sin(angle), mx, my
    return True


@kernel
def _fit_line(P, count, w, line):
    """Huber line of ``P[:count]`` into ``line`` (direction, point; see the module's docstring); ``w`` scratch."""
    for k in range(count):
        w[k] = 1.0
    if not _tls(P, w, count, line):
        return False
    for _ in range(FIT_ITERATIONS):
        dx, dy, px, py = line[0], line[1], line[2], line[3]
        for k in range(count):
            r = abs((P[k, 1] - py) * dx - (P[k, 0] - px) * dy)
            w[k] = 1.0 if r < HUBER_C else HUBER_C / r
        if not _tls(P, w, count, line):
            return False
        turn = abs(dx * line[1] - dy * line[0])
        move = max(abs(line[2] - px), abs(line[3] - py))
        if turn < FIT_TURN_RAD and move < FIT_MOVE_PX:
            break
    return True


@kernel
def edge_corners(image, quad, n_cells, out, work):
    """The corners (``out``, 4 x 2, px) where lines fitted to the marker's four outer edges meet, in the
    C-contiguous ``uint8`` ``image``, from the detector's ``quad`` (4 x 2, float64, the marker's corners in
    order); False where the edges cannot be measured (see the module's docstring), ``out`` then undefined."""
    h, w = image.shape
    if h < 2 or w < 2 or work.shape[0] < _REST + _EDGE_PROFILE_MAX:
        return False
    flat = image.reshape(h * w)
    S = work[_SIDES:_SIDES + 24].reshape((4, 6))
    L = work[_LINES:_LINES + 16].reshape((4, 4))
    wts = work[_WEIGHTS:_WEIGHTS + MAX_ALONG]
    P = work[_POINTS:_REST].reshape((4, MAX_ALONG, 2))
    side = _sides(quad, S)
    if not side >= MIN_SIDE_PX:
        return False
    cell = side / n_cells
    reach = min(max(0.45 * cell, 1.5), 6.0)  # within the border cell and its white surround
    n_along = int(min(max(side / 3.0, 8.0), float(MAX_ALONG)))
    m = int(2.0 * reach * 3.0) + 1
    step = 2.0 * reach / (m - 1)
    t_step = 0.7 / (n_along - 1)
    for i in range(4):
        ax, ay, dx, dy, nx, ny = S[i, 0], S[i, 1], S[i, 2], S[i, 3], S[i, 4], S[i, 5]
        for t in (0.15, 0.85):
            for o in (-reach, reach):
                if not _inside(image, ax + t * dx + o * nx, ay + t * dy + o * ny):
                    return False
    for i in range(4):
        ax, ay, dx, dy, nx, ny = S[i, 0], S[i, 1], S[i, 2], S[i, 3], S[i, 4], S[i, 5]
        count = 0
        for j in range(n_along):
            t = 0.15 + j * t_step
            bx, by = ax + t * dx, ay + t * dy
            # the two samples at each end, then inward from the dark end up to the first bright sample only
            # (the samples after it do not matter)
            x, y = bx - reach * nx, by - reach * ny
            sx, sy = step * nx, step * ny
            p0 = _sample(flat, w, h, x, y)
            p1 = _sample(flat, w, h, x + sx, y + sy)
            o = -reach + (m - 2) * step
            o1 = -reach + (m - 1) * step
            hi = 0.5 * (_sample(flat, w, h, bx + o * nx, by + o * ny) + _sample(flat, w, h, bx + o1 * nx, by + o1 * ny))
            lo = 0.5 * (p0 + p1)
            if not hi - lo > MIN_CONTRAST:
                continue
            mid = 0.5 * (lo + hi)
            if not p0 < mid:
                continue  # the first sample is already bright: no crossing
            y0 = p0
            y1 = p1
            k = 1
            x += sx
            y += sy
            while k < m - 1 and y1 < mid:
                k += 1
                x += sx
                y += sy
                y0, y1 = y1, _sample(flat, w, h, x, y)
            if not y1 >= mid:
                continue  # no sample reaches half-way
            # here y0 < mid <= y1, y1 the k-th sample
            x = -reach + (k - 1 + (mid - y0) / (y1 - y0)) * step
            P[i, count, 0] = bx + x * nx
            P[i, count, 1] = by + x * ny
            count += 1
        if count < MIN_PROFILES or not _fit_line(P[i], count, wts, L[i]):
            return False
    limit = 0.5 * cell + 1.0
    for i in range(4):
        p = (i + 3) % 4  # corner i joins edge i - 1 and edge i
        d1x, d1y, p1x, p1y = L[p, 0], L[p, 1], L[p, 2], L[p, 3]
        dx, dy, px, py = L[i, 0], L[i, 1], L[i, 2], L[i, 3]
        det = d1x * dy - d1y * dx
        if not abs(det) >= 1e-6:  # (nearly) parallel edges
            return False
        s = (dy * (px - p1x) - dx * (py - p1y)) / det
        ox, oy = p1x + s * d1x, p1y + s * d1y
        ex, ey = ox - quad[i, 0], oy - quad[i, 1]
        if not math.sqrt(ex * ex + ey * ey) <= limit:
            return False  # the fit wandered off (or is not finite): keep the detector's corners
        out[i, 0], out[i, 1] = ox, oy
    return True


@kernel
def _square_to_quad(quad, u, v):
    """The point (u, v) of the unit square (u along corner 0 -> 1, v along corner 0 -> 3) mapped onto ``quad``
    by the homography that takes the square's corners to the quad's (x, y); NaN where it is degenerate."""
    x0, y0, x1, y1 = quad[0, 0], quad[0, 1], quad[1, 0], quad[1, 1]
    x2, y2, x3, y3 = quad[2, 0], quad[2, 1], quad[3, 0], quad[3, 1]
    sx, sy = x0 - x1 + x2 - x3, y0 - y1 + y2 - y3
    g = h = 0.0
    if sx != 0.0 or sy != 0.0:
        dx1, dy1, dx2, dy2 = x1 - x2, y1 - y2, x3 - x2, y3 - y2
        den = dx1 * dy2 - dx2 * dy1
        if den == 0.0:
            return np.nan, np.nan
        g = (sx * dy2 - dx2 * sy) / den
        h = (dx1 * sy - sx * dy1) / den
    a, b, d, e = x1 - x0 + g * x1, x3 - x0 + h * x3, y1 - y0 + g * y1, y3 - y0 + h * y3
    w = g * u + h * v + 1.0
    if not abs(w) > 1e-12:  # the point maps to infinity (or the quad is not finite)
        return np.nan, np.nan
    return (a * u + b * v + x0) / w, (d * u + e * v + y0) / w


@kernel
def _local_cell(quad, side, s, bx, by, nx, ny):
    """How far (px) from (bx, by), a point on side ``side`` of ``quad``, along the inward normal (nx, ny), the line
    one cell (``s``, a fraction of the side) inside that side lies, by the quad's homography: the band's width
    there without blur; NaN where the lines do not meet or the homography is degenerate."""
    if side == 0:
        ax, ay = _square_to_quad(quad, 0.0, s)
        cx, cy = _square_to_quad(quad, 1.0, s)
    elif side == 1:
        ax, ay = _square_to_quad(quad, 1.0 - s, 0.0)
        cx, cy = _square_to_quad(quad, 1.0 - s, 1.0)
    elif side == 2:
        ax, ay = _square_to_quad(quad, 1.0, 1.0 - s)
        cx, cy = _square_to_quad(quad, 0.0, 1.0 - s)
    else:
        ax, ay = _square_to_quad(quad, s, 1.0)
        cx, cy = _square_to_quad(quad, s, 0.0)
    dx, dy = cx - ax, cy - ay
    den = nx * dy - ny * dx
    if not abs(den) > 1e-12:
        return np.nan
    return ((ax - bx) * dy - (ay - by) * dx) / den


@kernel
def band_width(image, quad, n_cells, side_of, ts, work):
    """Width (px) of the black border band of ``quad`` in the C-contiguous ``uint8`` ``image``, across the
    sides ``side_of[k]`` at fractions ``ts[k]`` of their length (where a white data cell lies behind the
    border): the median of the widths measured, each as it would be with the quad's mean cell (perspective
    taken out); NaN where nothing could be (see the module's docstring)."""
    h, w = image.shape
    n = ts.shape[0]
    if h < 2 or w < 2 or n == 0 or side_of.shape[0] != n:
        return np.nan
    flat = image.reshape(h * w)
    S = work[_SIDES:_SIDES + 24].reshape((4, 6))
    side = _sides(quad, S)
    cell = side / n_cells
    if not cell >= 4.0:
        return np.nan
    m = int(2.3 * cell * 3.0) + 2
    if work.shape[0] < _REST + n + m:
        return np.nan  # no profile of this length fits in an image the work was sized for
    widths = work[_REST:_REST + n]
    prof = work[_REST + n:_REST + n + m]
    step = 2.3 / (m - 1) * cell
    start = -0.6 * cell
    stop = start + (m - 1) * step
    unmeasured = 0  # bit i: side i has a profile outside the image
    for k in range(n):  # a side is measured only when all its profiles lie in the image
        i = side_of[k]
        if i < 0 or i > 3:
            return np.nan
        bx, by = S[i, 0] + ts[k] * S[i, 2], S[i, 1] + ts[k] * S[i, 3]
        nx, ny = -S[i, 4], -S[i, 5]  # inward
        if not (_inside(image, bx + start * nx, by + start * ny) and _inside(image, bx + stop * nx, by + stop * ny)):
            unmeasured |= 1 << i
    count = 0
    for k in range(n):
        i = side_of[k]
        if unmeasured & (1 << i):
            continue
        bx, by = S[i, 0] + ts[k] * S[i, 2], S[i, 1] + ts[k] * S[i, 3]
        nx, ny = -S[i, 4], -S[i, 5]
        dark = np.inf
        x, y = bx + start * nx, by + start * ny
        sx, sy = step * nx, step * ny
        for j in range(m):
            v = _sample(flat, w, h, x, y)
            prof[j] = v
            dark = min(dark, v)
            x += sx
            y += sy
        bright = 0.25 * (prof[0] + prof[1] + prof[m - 2] + prof[m - 1])
        if not bright - dark >= MIN_CONTRAST:
            continue
        level = 0.5 * (dark + bright)
        k0 = 0
        while k0 < m and not prof[k0] < level:
            k0 += 1
        k1 = m - 1
        while k1 >= 0 and not prof[k1] < level:
            k1 -= 1
        if k0 == 0 or k0 == m or k1 == m - 1:
            continue
        a0, a1 = prof[k0 - 1], prof[k0]  # a0 >= level > a1
        b0, b1 = prof[k1], prof[k1 + 1]  # b0 < level <= b1
        x_in = start + (k0 - 1 + (a0 - level) / (a0 - a1)) * step
        x_out = start + (k1 + (level - b0) / (b1 - b0)) * step
        width = x_out - x_in
        if BAND_MIN_CELLS * cell < width < BAND_MAX_CELLS * cell:
            # perspective: the band here is as wide as the quad's cell here, not its mean cell
            local = _local_cell(quad, i, 1.0 / n_cells, bx, by, nx, ny)
            if math.isfinite(local) and local > 0.0:
                corrected = width - local + cell
                if BAND_MIN_CELLS * cell < corrected < BAND_MAX_CELLS * cell:  # bounded as the raw width is
                    widths[count] = corrected
                    count += 1
    if count < BAND_MIN_WIDTHS:
        return np.nan
    for a in range(1, count):  # insertion sort: a few dozen widths
        v = widths[a]
        b = a - 1
        while b >= 0 and widths[b] > v:
            widths[b + 1] = widths[b]
            b -= 1
        widths[b + 1] = v
    half = count // 2
    return widths[half] if count % 2 else 0.5 * (widths[half - 1] + widths[half])


@kernel
def shift_edges(quad, d, out, work):
    """The quad with every side moved inward by ``d`` px, corners re-intersected, into ``out``; False where a
    corner's two sides are parallel or a corner is not finite."""
    S = work[_SIDES:_SIDES + 24].reshape((4, 6))
    if not math.isfinite(_sides(quad, S)) or not math.isfinite(d):
        return False
    for i in range(4):
        p = (i + 3) % 4  # corner i joins sides i - 1 and i: n_p . v = n_i . v = -d
        n1x, n1y, n2x, n2y = S[p, 4], S[p, 5], S[i, 4], S[i, 5]
        det = n1x * n2y - n1y * n2x
        if not abs(det) > 1e-12:
            return False
        out[i, 0] = quad[i, 0] - d * (n2y - n1y) / det
        out[i, 1] = quad[i, 1] - d * (n1x - n2x) / det
    return True


@kernel
def refine(image, quad, n_cells, side_of, ts, out, work):
    """The detector's refinement of one marker: :func:`edge_corners`, then, where :func:`band_width` measures
    the border, the edges moved in by the black growth ``d`` it shows (``side = n c + 2 d`` and ``band = c +
    2 d``) when ``|d|`` is under 0.3 cell. Returns 0 where the edges cannot be measured (``out`` undefined),
    1 with the edge corners in ``out``, 2 with them moved in."""
    if not edge_corners(image, quad, n_cells, out, work):
        return 0
    band = band_width(image, out, n_cells, side_of, ts, work)
    if not math.isfinite(band):
        return 1
    S = work[_SIDES:_SIDES + 24].reshape((4, 6))
    side = _sides(out, S)
    cell = (side - band) / (n_cells - 1)
    grow = 0.5 * (band - cell)
    if not abs(grow) < 0.3 * cell:
        return 1
    P = work[_POINTS:_POINTS + 8].reshape((4, 2))
    for i in range(4):
        P[i, 0], P[i, 1] = out[i, 0], out[i, 1]
    if not shift_edges(P, grow, out, work):
        for i in range(4):
            out[i, 0], out[i, 1] = P[i, 0], P[i, 1]
        return 1
    return 2
