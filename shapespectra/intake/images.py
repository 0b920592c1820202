"""The pixel size an image declares in its header, read without decoding it.

A texture of a few kilobytes can declare a hundred thousand pixels a side; whoever decodes it
(a web page showing the textured model) pays for every pixel. The readers refuse images past
:attr:`.limits.ReadLimits.max_image_pixels` from their headers (Pillow reads only the header
until asked for the pixels; KTX2 by its fixed header).
"""

from __future__ import annotations

import io
import struct
import warnings

from ..errors import MeshError

KTX2_MAGIC = b"\xabKTX 20\xbb\r\n\x1a\n"


def image_size(data: bytes) -> tuple[int, int] | None:
    """``(width, height)`` an image's header declares, or ``None`` when it is no image format known here."""
    if data[:12] == KTX2_MAGIC and len(data) >= 28:
        width, height = struct.unpack_from("<II", data, 20)
        return width, height
    from PIL import Image

    Image.init()
    # each of Pillow's image plugins in turn, as Image.open tries them, without its own refusal of
    # large images (the caller decides, and needs the size for its message)
    for format_id in Image.ID:
        factory, accept = Image.OPEN[format_id]
        if accept is not None and not accept(data[:16]):
            continue
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                image = factory(io.BytesIO(data), "")
            return image.size
        except (OSError, ValueError, SyntaxError, IndexError, TypeError, KeyError, struct.error, EOFError):
            continue
    return None


def check_image(name: str, data: bytes, max_pixels: int) -> None:
    """Refuse an image of more than ``max_pixels`` pixels (one whose header no reader here knows is
    no image a web page decodes either, and passes)."""
    size = image_size(data)
    if size is None:
        return
    width, height = size
    if width * height > max_pixels:
        raise MeshError(
            f"the image {name} declares {width:,} x {height:,} pixels, more than the limit of "
            f"{max_pixels:,} pixels (MAX_IMAGE_PIXELS); scale it down"
        )
