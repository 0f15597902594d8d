"""A minimal reader and writer for single-part scanline OpenEXR files (what vdb_render and
shaft-render write): NONE, ZIPS and ZIP compression, HALF / FLOAT / UINT channels.

Debian 12 has no Python OpenEXR binding, and the bench must run with /usr/bin/python3
and Debian's numpy only. Format reference: "OpenEXR File Layout" (openexr.com).
"""
import struct
import zlib

import numpy as np

_MAGIC = 20000630
_LINES_PER_CHUNK = {0: 1, 2: 1, 3: 16}  # NONE, ZIPS, ZIP
_DTYPE = {0: np.dtype("<u4"), 1: np.dtype("<f2"), 2: np.dtype("<f4")}


def _cstr(buf, pos):
    end = buf.index(b"\0", pos)
    return buf[pos:end].decode("latin-1"), end + 1


def _header(buf):
    magic, version = struct.unpack_from("<ii", buf, 0)
    if magic != _MAGIC:
        raise ValueError("not an OpenEXR file (bad magic number)")
    if version & 0x200 or version & 0x1000:
        raise ValueError("tiled or multi-part EXR files are not supported")
    pos, attrs = 8, {}
    while buf[pos] != 0:
        name, pos = _cstr(buf, pos)
        typ, pos = _cstr(buf, pos)
        (size,) = struct.unpack_from("<i", buf, pos)
        pos += 4
        attrs[name] = (typ, buf[pos:pos + size])
        pos += size
    return attrs, pos + 1


def _channels(raw):
    out, pos = [], 0
    while raw[pos] != 0:
        name, pos = _cstr(raw, pos)
        ptype, _linear, xs, ys = struct.unpack_from("<iB3xii", raw, pos)
        pos += 16
        if xs != 1 or ys != 1:
            raise ValueError(f"channel {name}: subsampled channels are not supported")
        out.append((name, ptype))
    return out


def _unzip(data, raw_size):
    """EXR ZIP: zlib, then a byte delta predictor, then two interleaved halves."""
    t = np.frombuffer(zlib.decompress(data), dtype=np.uint8)
    if t.size != raw_size:
        raise ValueError("corrupt ZIP chunk")
    # decoding of the predictor t[i] = t[i-1] + d[i] - 128, i.e. a running sum mod 256
    t = (np.cumsum(t.astype(np.int64) - 128) + 128) % 256
    t = t.astype(np.uint8)
    half = (raw_size + 1) // 2
    out = np.empty(raw_size, dtype=np.uint8)
    out[0::2] = t[:half]
    out[1::2] = t[half:]
    return out.tobytes()


def read_exr(path):
    """Returns (channels, attributes): channels maps a name to a float64 array of shape
    (height, width); attributes maps string attribute names to their text."""
    with open(path, "rb") as f:
        buf = f.read()
    attrs, pos = _header(buf)
    chans = _channels(attrs["channels"][1])
    comp = attrs["compression"][1][0]
    if comp not in _LINES_PER_CHUNK:
        raise ValueError(f"{path}: compression {comp} is not supported (NONE, ZIPS, ZIP only)")
    xmin, ymin, xmax, ymax = struct.unpack("<iiii", attrs["dataWindow"][1])
    width, height = xmax - xmin + 1, ymax - ymin + 1
    lines = _LINES_PER_CHUNK[comp]
    nchunks = (height + lines - 1) // lines
    offsets = struct.unpack_from(f"<{nchunks}Q", buf, pos)
    images = {name: np.zeros((height, width)) for name, _ in chans}
    for off in offsets:
        y, size = struct.unpack_from("<ii", buf, off)
        data = buf[off + 8:off + 8 + size]
        row0 = y - ymin
        nrows = min(lines, height - row0)
        raw_size = sum(_DTYPE[p].itemsize for _, p in chans) * width * nrows
        if comp != 0 and size < raw_size:
            data = _unzip(data, raw_size)
        p = 0
        for r in range(nrows):
            for name, ptype in chans:
                dt = _DTYPE[ptype]
                n = width * dt.itemsize
                images[name][row0 + r] = np.frombuffer(data, dtype=dt, count=width, offset=p)
                p += n
    text = {k: v[1].decode("utf-8", "replace") for k, v in attrs.items() if v[0] == "string"}
    return images, text


def _attr(name, typ, payload):
    return name.encode() + b"\0" + typ.encode() + b"\0" + struct.pack("<i", len(payload)) + payload


def write_exr(path, channels):
    """Writes float32 channels (name -> (height, width) array) as an uncompressed scanline
    EXR (enough for a derived image such as an extrapolated reference)."""
    names = sorted(channels)
    height, width = channels[names[0]].shape
    chlist = b"".join(n.encode() + b"\0" + struct.pack("<iB3xii", 2, 0, 1, 1) for n in names) + b"\0"
    box = struct.pack("<iiii", 0, 0, width - 1, height - 1)
    header = (struct.pack("<ii", _MAGIC, 2) + _attr("channels", "chlist", chlist) +
              _attr("compression", "compression", b"\0") + _attr("dataWindow", "box2i", box) +
              _attr("displayWindow", "box2i", box) + _attr("lineOrder", "lineOrder", b"\0") +
              _attr("pixelAspectRatio", "float", struct.pack("<f", 1.0)) +
              _attr("screenWindowCenter", "v2f", struct.pack("<ff", 0, 0)) +
              _attr("screenWindowWidth", "float", struct.pack("<f", 1.0)) + b"\0")
    line_bytes = 4 * width * len(names)
    first = len(header) + 8 * height
    offsets = struct.pack(f"<{height}Q", *[first + y * (8 + line_bytes) for y in range(height)])
    body = bytearray()
    for y in range(height):
        body += struct.pack("<ii", y, line_bytes)
        for n in names:
            body += np.asarray(channels[n][y], dtype="<f4").tobytes()
    with open(path, "wb") as f:
        f.write(header + offsets + bytes(body))
