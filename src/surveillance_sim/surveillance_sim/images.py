"""Pictures without an imaging library: RGB canvases, PNG and animated GIF files.

The report draws with numpy onto ``(height, width, 3)`` ``uint8`` arrays and writes them
with :func:`png_bytes` (8-bit RGB, zlib-compressed, CRC-checked chunks) and
:func:`gif_bytes` (89a, one global palette, LZW, looping). Text is drawn with a 3x5
pixel font scaled up, enough for axis numbers and legends.
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Sequence

import numpy as np

Color = tuple[int, int, int]

# 3x5 glyphs: five rows of three pixels, top to bottom, '#' = ink.
_FONT = """
0 ### #.# #.# #.# ###|1 .#. ##. .#. .#. ###|2 ### ..# ### #.. ###|3 ### ..# .## ..# ###
4 #.# #.# ### ..# ..#|5 ### #.. ### ..# ###|6 ### #.. ### #.# ###|7 ### ..# .#. .#. .#.
8 ### #.# ### #.# ###|9 ### #.# ### ..# ###|A .#. #.# ### #.# #.#|B ##. #.# ##. #.# ##.
C .## #.. #.. #.. .##|D ##. #.# #.# #.# ##.|E ### #.. ##. #.. ###|F ### #.. ##. #.. #..
G .## #.. #.# #.# .##|H #.# #.# ### #.# #.#|I ### .#. .#. .#. ###|J ..# ..# ..# #.# .#.
K #.# #.# ##. #.# #.#|L #.. #.. #.. #.. ###|M #.# ### ### #.# #.#|N ##. #.# #.# #.# #.#
O .#. #.# #.# #.# .#.|P ##. #.# ##. #.. #..|Q .#. #.# #.# ##. .##|R ##. #.# ##. #.# #.#
S .## #.. .#. ..# ##.|T ### .#. .#. .#. .#.|U #.# #.# #.# #.# ###|V #.# #.# #.# #.# .#.
W #.# #.# ### ### #.#|X #.# #.# .#. #.# #.#|Y #.# #.# .#. .#. .#.|Z ### ..# .#. #.. ###
- ... ... ### ... ...|. ... ... ... ... .#.|: ... .#. ... .#. ...|/ ..# ..# .#. #.. #..
( .#. #.. #.. #.. .#.|) .#. ..# ..# ..# .#.|= ... ### ... ### ...|, ... ... ... .#. #..
% #.# ..# .#. #.. #.#|+ ... .#. ### .#. ...|_ ... ... ... ... ###|> #.. .#. ..# .#. #..
"""
_GLYPHS = {
    entry[0]: entry[2:].replace(" ", "")
    for entry in _FONT.replace("\n", "|").split("|")
    if entry.strip()
}
_GLYPHS[" "] = "." * 15


def canvas(height: int, width: int, color: Color = (255, 255, 255)) -> np.ndarray:
    """A new ``height`` x ``width`` RGB image filled with ``color``."""
    img = np.empty((height, width, 3), dtype=np.uint8)
    img[:] = color
    return img


def fill(img: np.ndarray, box: tuple[int, int, int, int], color: Color) -> None:
    """Fill the rectangle ``box = (top, left, height, width)`` (clipped to the image)."""
    top, left, height, width = box
    h, w = img.shape[:2]
    t, b = max(0, top), min(h, top + height)
    lft, r = max(0, left), min(w, left + width)
    if t < b and lft < r:
        img[t:b, lft:r] = color


def line(
    img: np.ndarray,
    start: tuple[float, float],
    end: tuple[float, float],
    color: Color,
    width: int = 1,
) -> None:
    """A straight line from ``start`` to ``end`` (``(y, x)`` pixels), ``width`` thick."""
    (y0, x0), (y1, x1) = start, end
    n = int(max(abs(y1 - y0), abs(x1 - x0))) + 1
    ys = np.rint(np.linspace(y0, y1, n)).astype(int)
    xs = np.rint(np.linspace(x0, x1, n)).astype(int)
    half = width // 2
    for y, x in zip(ys, xs, strict=True):
        fill(img, (y - half, x - half, width, width), color)


def text_width(text: str, scale: int = 2) -> int:
    """Width in pixels of ``text`` drawn with :func:`text`."""
    return max(0, len(text) * 4 * scale - scale)


def text(img: np.ndarray, at: tuple[int, int], s: str, color: Color, scale: int = 2) -> None:
    """Draw ``s`` with its top-left corner at ``at`` (upper-cased; unknown glyphs blank)."""
    top, left = at
    for i, ch in enumerate(s.upper()):
        glyph = _GLYPHS.get(ch, _GLYPHS[" "])
        x0 = left + i * 4 * scale
        for k, mark in enumerate(glyph):
            if mark == "#":
                row, col = divmod(k, 3)
                fill(img, (top + row * scale, x0 + col * scale, scale, scale), color)


def _chunk(kind: bytes, data: bytes) -> bytes:
    return (
        struct.pack(">I", len(data))
        + kind
        + data
        + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)
    )


def png_bytes(img: np.ndarray) -> bytes:
    """An 8-bit RGB PNG file of ``img`` (``(h, w, 3)`` ``uint8``)."""
    if img.ndim != 3 or img.shape[2] != 3 or img.dtype != np.uint8:
        raise ValueError("png_bytes: expected an (h, w, 3) uint8 array")
    h, w = img.shape[:2]
    rows = np.concatenate([np.zeros((h, 1), dtype=np.uint8), img.reshape(h, w * 3)], axis=1)
    header = struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0)
    return (
        b"\x89PNG\r\n\x1a\n"
        + _chunk(b"IHDR", header)
        + _chunk(b"IDAT", zlib.compress(rows.tobytes(), 6))
        + _chunk(b"IEND", b"")
    )


def palette_indices(img: np.ndarray, palette: Sequence[Color]) -> np.ndarray:
    """``img`` as indices into ``palette``; every pixel's colour must be in it."""
    h, w = img.shape[:2]
    keys = (img[..., 0].astype(np.int32) << 16) | (img[..., 1].astype(np.int32) << 8) | img[..., 2]
    table = np.array([(r << 16) | (g << 8) | b for r, g, b in palette], dtype=np.int32)
    order = np.argsort(table)
    pos = np.searchsorted(table[order], keys.reshape(-1))
    pos = np.minimum(pos, len(table) - 1)
    idx = order[pos]
    if not np.array_equal(table[idx], keys.reshape(-1)):
        raise ValueError("palette_indices: the image has a colour outside the palette")
    return idx.astype(np.uint8).reshape(h, w)


def _lzw(indices: bytes, min_bits: int) -> bytes:
    """GIF's variable-width LZW code stream of ``indices``, packed LSB first."""
    clear, end = 1 << min_bits, (1 << min_bits) + 1
    out = bytearray()
    acc = nacc = 0
    bits = min_bits + 1

    def emit(code: int) -> None:
        nonlocal acc, nacc
        acc |= code << nacc
        nacc += bits
        while nacc >= 8:
            out.append(acc & 0xFF)
            acc >>= 8
            nacc -= 8

    table: dict[int, int] = {}
    nxt = end + 1
    emit(clear)
    if not indices:
        emit(end)
        return bytes(out) + (bytes([acc]) if nacc else b"")
    prefix = indices[0]
    for c in indices[1:]:
        key = (prefix << 8) | c
        code = table.get(key)
        if code is not None:
            prefix = code
            continue
        emit(prefix)
        if nxt < 4096:
            table[key] = nxt
            nxt += 1
            if nxt > (1 << bits) and bits < 12:
                bits += 1
        else:
            emit(clear)
            table.clear()
            nxt = end + 1
            bits = min_bits + 1
        prefix = c
    emit(prefix)
    emit(end)
    if nacc:
        out.append(acc & 0xFF)
    return bytes(out)


def gif_bytes(frames: Sequence[np.ndarray], palette: Sequence[Color], delay_cs: int = 10) -> bytes:
    """An animated, looping GIF of index ``frames`` (equal ``(h, w)`` ``uint8``) in ``palette``.

    ``delay_cs`` is the time each frame shows, in hundredths of a second.
    """
    if not frames:
        raise ValueError("gif_bytes: no frames")
    if not 2 <= len(palette) <= 256:
        raise ValueError("gif_bytes: a palette has 2 to 256 colours")
    h, w = frames[0].shape
    size_bits = max(1, (len(palette) - 1).bit_length())
    colors = list(palette) + [(0, 0, 0)] * ((1 << size_bits) - len(palette))
    out = bytearray(b"GIF89a")
    out += struct.pack("<HHBBB", w, h, 0x80 | 0x70 | (size_bits - 1), 0, 0)
    out += bytes(v for c in colors for v in c)
    out += b"\x21\xff\x0bNETSCAPE2.0\x03\x01\x00\x00\x00"
    min_bits = max(2, size_bits)
    for frame in frames:
        if frame.shape != (h, w):
            raise ValueError("gif_bytes: frames differ in size")
        out += b"\x21\xf9\x04\x04" + struct.pack("<H", delay_cs) + b"\x00\x00"
        out += b"\x2c" + struct.pack("<HHHHB", 0, 0, w, h, 0)
        out.append(min_bits)
        data = _lzw(frame.tobytes(), min_bits)
        for i in range(0, len(data), 255):
            block = data[i : i + 255]
            out.append(len(block))
            out += block
        out.append(0)
    out.append(0x3B)
    return bytes(out)
