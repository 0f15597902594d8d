"""shaft scene `keys` (docs/animation.md) on the Python side: evaluation as shaft-render does
it, and the reduction of per-frame samples to linear keys.

Pure Python (no bpy): the exporter samples Blender at every frame of the range and calls
`linear_keys`; the importer evaluates a scene's tracks with `track_at` at every integer
frame and writes the reduced samples as linear fcurve keys; the round-trip test compares
two scenes' keys with `frames_of`/`track_at`.
"""

import math

TARGETS_CAMERA = ("camera.from", "camera.to", "camera.fov")
LIGHT_FIELDS = ("intensity", "position", "direction", "color")


def _as_list(v):
    return [float(x) for x in v] if isinstance(v, (list, tuple)) else [float(v)]


def key_time(keys, k):
    """A key's time in seconds (frame f is at (f - start_frame) / fps)."""
    if "time" in k:
        return float(k["time"])
    return (float(k["frame"]) - float(keys.get("start_frame", 1))) / float(keys.get("fps", 24.0))


def frame_at_time(keys, t):
    return float(keys.get("start_frame", 1)) + t * float(keys.get("fps", 24.0))


def track_at(keys, target, frame):
    """The value (a list) of track `target` at `frame`, as shaft-render evaluates it: linear
    or smoothstep between keys, held before the first and after the last; directions are
    normalised after interpolation."""
    pts = keys[target]
    t = (float(frame) - float(keys.get("start_frame", 1))) / float(keys.get("fps", 24.0))
    times = [key_time(keys, k) for k in pts]
    if t <= times[0]:
        v = _as_list(pts[0]["value"])
    elif t >= times[-1]:
        v = _as_list(pts[-1]["value"])
    else:
        i = 0
        while times[i + 1] < t:
            i += 1
        f = (t - times[i]) / (times[i + 1] - times[i])
        if pts[i].get("interpolation", "linear") == "smooth":
            f = f * f * (3.0 - 2.0 * f)
        a, b = _as_list(pts[i]["value"]), _as_list(pts[i + 1]["value"])
        v = [a[j] + (b[j] - a[j]) * f for j in range(len(a))]
    if target.endswith(".direction"):
        n = math.sqrt(sum(x * x for x in v))
        v = [x / n for x in v] if n > 0 else v
    return v


def tracks(keys):
    return [k for k in keys if k not in ("fps", "start_frame")]


def frames_of(keys):
    """The integer frames a scene's keys span: [first key, last key] over all tracks."""
    lo, hi = None, None
    for target in tracks(keys):
        for k in keys[target]:
            f = frame_at_time(keys, key_time(keys, k))
            lo = f if lo is None else min(lo, f)
            hi = f if hi is None else max(hi, f)
    if lo is None:
        return []
    return list(range(int(math.floor(lo + 1e-9)), int(math.ceil(hi - 1e-9)) + 1))


def _close(a, b, tol):
    return all(abs(x - y) <= tol * (1.0 + abs(x) + abs(y)) for x, y in zip(a, b))


def reduce_samples(samples, tol=1e-7):
    """Indices of the samples [(frame, [values])] to keep as linear keys: the first and the
    last, and every sample the straight line between its kept neighbours misses (runs of
    identical values and linear stretches collapse to their ends). Exact at every sample
    to `tol` (relative)."""
    n = len(samples)
    if n <= 2:
        return list(range(n))
    keep = [0]
    a = 0
    j = 2
    while j < n:
        # Can the segment a -> j stand for every sample strictly between them?
        fa, va = samples[a]
        fj, vj = samples[j]
        ok = True
        for m in range(a + 1, j):
            fm, vm = samples[m]
            s = (fm - fa) / (fj - fa)
            if not _close(vm, [x + (y - x) * s for x, y in zip(va, vj)], tol):
                ok = False
                break
        if not ok:
            a = j - 1
            keep.append(a)
        j += 1
    keep.append(n - 1)
    return keep


def linear_keys(samples, tol=1e-7):
    """shaft keys [{"frame", "value"}] (linear) for per-frame samples, or None when the value
    never changes (no track needed)."""
    if not samples or all(_close(v, samples[0][1], tol) for _, v in samples):
        return None
    out = []
    for i in reduce_samples(samples, tol):
        f, v = samples[i]
        out.append({"frame": int(f), "value": v[0] if len(v) == 1 else list(v)})
    return out
