"""Reading image files (issue 9): EXIF orientation, deep bit depths, the pixel limit, folders,
reduced JPEG decoding."""

from __future__ import annotations

import io
import os
import struct
import zlib
from pathlib import Path

import numpy as np
import pytest
from PIL import Image, ImageOps

from objchange.core.image import MAX_PIXELS_ENV, image_size, read_image

PENN = "data/PennFudanPed/PNGImages/FudanPed00001.png"


def save_jpeg(path: Path, rgb: np.ndarray, orientation: int = 1) -> Path:
    exif = Image.Exif()
    exif[0x0112] = orientation
    Image.fromarray(rgb).save(path, quality=95, exif=exif.tobytes())
    return path


def write_tiff32(path: Path, values: np.ndarray, sample_format: int) -> Path:
    """A baseline uncompressed one-channel 32-bit TIFF (SampleFormat 1 uint, 2 int, 3 float),
    written by hand so that the sample format is exactly the one asked for."""
    h, w = values.shape
    data = np.ascontiguousarray(values).astype(values.dtype.newbyteorder("<")).tobytes()
    entries = [(256, w), (257, h), (258, 32), (259, 1), (262, 1), (273, 0), (277, 1), (278, h),
               (279, len(data)), (339, sample_format)]
    data_offset = 8 + 2 + 12 * len(entries) + 4
    out = b"II*\x00" + struct.pack("<I", 8) + struct.pack("<H", len(entries))
    for tag, value in entries:
        value = data_offset if tag == 273 else value
        out += struct.pack("<HHII", tag, 4, 1, value)
    path.write_bytes(out + struct.pack("<I", 0) + data)
    return path


def png_header_only(path: Path, width: int, height: int) -> Path:
    """A PNG whose header claims ``width`` x ``height`` (no pixel data: PIL reads headers
    lazily, as a decompression bomb's header would be read)."""
    ihdr = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)

    def chunk(kind: bytes, body: bytes) -> bytes:
        return (struct.pack(">I", len(body)) + kind + body
                + struct.pack(">I", zlib.crc32(kind + body) & 0xFFFFFFFF))

    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IEND", b""))
    return path


@pytest.mark.parametrize("orientation", range(1, 9))
def test_exif_orientation_matches_pil_exif_transpose(tmp_path: Path, orientation: int) -> None:
    rng = np.random.default_rng(orientation)
    stored = rng.integers(0, 256, (48, 80, 3), dtype=np.uint8)
    path = save_jpeg(tmp_path / "o.jpg", stored, orientation)
    with Image.open(path) as im:
        want = np.asarray(ImageOps.exif_transpose(im).convert("RGB"))
    got = read_image(path)
    np.testing.assert_array_equal(got, want)
    assert image_size(path) == (want.shape[1], want.shape[0])


def test_phone_photo_with_orientation_6_reads_upright(shared_dir: Path, tmp_path: Path) -> None:
    upright = read_image(shared_dir / PENN)
    # A phone stores the sensor's pixels and tags "rotate 90 degrees clockwise to display".
    path = save_jpeg(tmp_path / "phone.jpg", np.ascontiguousarray(np.rot90(upright, 1)), 6)
    got = read_image(path)
    assert got.shape == upright.shape
    assert image_size(path) == (upright.shape[1], upright.shape[0])
    assert np.abs(got.astype(int) - upright.astype(int)).mean() < 3.0


def test_uint32_tiff_is_scaled_from_its_full_range(tmp_path: Path) -> None:
    values = np.array([[0, 1, 65536, 2**31 - 1], [2**31, 2**32 - 1, 70000, 3 * 2**30]],
                      dtype=np.uint32)
    got = read_image(write_tiff32(tmp_path / "u32.tif", values, 1))
    want = np.round(values.astype(np.float64) * 255 / (2**32 - 1)).astype(np.uint8)
    np.testing.assert_array_equal(got[:, :, 0], want)
    np.testing.assert_array_equal(got[:, :, 1], want)


def test_int32_tiff_is_scaled_and_negative_values_refused(tmp_path: Path) -> None:
    values = np.array([[0, 2**31 - 1], [2**30, 65536 * 3]], dtype=np.int32)
    got = read_image(write_tiff32(tmp_path / "i32.tif", values, 2))
    want = np.round(values.astype(np.float64) * 255 / (2**31 - 1)).astype(np.uint8)
    np.testing.assert_array_equal(got[:, :, 0], want)
    values[0, 0] = -5
    with pytest.raises(ValueError, match=r"non-negative 32-bit integer pixels, got a minimum "
                                         r"of -5"):
        read_image(write_tiff32(tmp_path / "neg.tif", values, 2), name="query")


def test_float_tiff_in_unit_range_is_scaled_and_others_refused(tmp_path: Path) -> None:
    values = np.linspace(0, 1, 64, dtype=np.float32).reshape(8, 8)
    path = tmp_path / "f.tif"
    Image.fromarray(values).save(path)
    got = read_image(path)
    np.testing.assert_array_equal(got[:, :, 2], np.round(values.astype(np.float64) * 255))
    Image.fromarray(values * 300).save(path)
    with pytest.raises(ValueError, match=r"query \(.*f.tif\): expected floating-point pixels "
                                         r"in \[0, 1\], got \[0, 300\]"):
        read_image(path, name="query")


def test_pixel_limit_names_the_limit_and_how_to_raise_it(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    bomb = png_header_only(tmp_path / "bomb.png", 20000, 20000)
    with pytest.raises(ValueError, match=r"query: .*bomb.png has 20000 x 20000 = 400,000,000 "
                                         r"pixels, more than the limit of 89,478,485.*"
                                         + MAX_PIXELS_ENV):
        image_size(bomb, name="query")
    monkeypatch.setenv(MAX_PIXELS_ENV, "400000000")
    assert image_size(bomb) == (20000, 20000)
    small = tmp_path / "small.png"
    Image.fromarray(np.zeros((40, 40, 3), np.uint8)).save(small)
    monkeypatch.setenv(MAX_PIXELS_ENV, "1000")
    with pytest.raises(ValueError, match=r"1,600 pixels, more than the limit of 1,000"):
        read_image(small)
    monkeypatch.setenv(MAX_PIXELS_ENV, "many")
    with pytest.raises(ValueError, match=MAX_PIXELS_ENV + r": expected a positive integer"):
        read_image(small)


def test_folder_given_as_image(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"query: .* is a folder, expected an image file"):
        read_image(tmp_path, name="query")
    with pytest.raises(ValueError, match=r"is a folder, expected an image file"):
        image_size(tmp_path)


def test_fifo_and_device_given_as_image_are_named_not_missing(tmp_path: Path) -> None:
    fifo = tmp_path / "pipe.png"
    os.mkfifo(fifo)  # opening it to read would block until a writer came
    with pytest.raises(ValueError, match=r"^query: .*pipe.png is a FIFO \(named pipe\), "
                       r"expected an image file$"):
        read_image(fifo, name="query")
    with pytest.raises(ValueError, match=r"^image: /dev/zero is a character device, expected "
                       r"an image file$"):
        image_size("/dev/zero")
    with pytest.raises(FileNotFoundError, match=r"^image: no such image file: "):
        read_image(tmp_path / "none.png")


def test_jpeg_decoded_reduced_but_at_least_the_size_asked(shared_dir: Path,
                                                          tmp_path: Path) -> None:
    photo = np.asarray(Image.fromarray(read_image(shared_dir / PENN)).resize((1600, 1200)))
    path = save_jpeg(tmp_path / "big.jpg", photo)
    assert read_image(path, at_least=(400, 300)).shape == (300, 400, 3)
    assert read_image(path, at_least=(401, 300)).shape == (600, 800, 3)
    assert read_image(path).shape == (1200, 1600, 3)
    # Upright sizes: an orientation-6 photo stored 1200 x 1600 is read 1600 x 1200.
    turned = save_jpeg(tmp_path / "turned.jpg", np.ascontiguousarray(np.rot90(photo, 1)), 6)
    assert read_image(turned, at_least=(400, 300)).shape == (300, 400, 3)
    png = tmp_path / "big.png"
    buf = io.BytesIO()
    Image.fromarray(photo).save(buf, format="PNG")
    png.write_bytes(buf.getvalue())
    assert read_image(png, at_least=(400, 300)).shape == (1200, 1600, 3)


def test_large_jpeg_is_prepared_from_a_reduced_decode(shared_dir: Path, tmp_path: Path) -> None:
    from objchange.core.prepare import prepare_image
    from objchange.core.resize import resize_rgb

    photo = np.asarray(Image.fromarray(read_image(shared_dir / PENN)).resize((2400, 1600)))
    path = save_jpeg(tmp_path / "photo.jpg", photo)
    image = prepare_image(path)
    assert image.image_size == (2400, 1600) and image.working_size == (1024, 672)
    assert image.rgb.shape == (800, 1200, 3)  # 1/2 decode: the smallest >= 1024 x 672
    full = resize_rgb(read_image(path), (1024, 672))
    assert np.abs(image.working.astype(int) - full.astype(int)).mean() < 2.0
    turned = save_jpeg(tmp_path / "turned.jpg", np.ascontiguousarray(np.rot90(photo, 1)), 6)
    assert prepare_image(turned).image_size == (2400, 1600)


def png_with_exif(path: Path, rgb: np.ndarray, orientation: int, *, after_pixels: bool) -> Path:
    """A PNG holding ``rgb`` with an eXIf chunk (``orientation``) before or after its pixel
    data (both are found in files; PIL reads a late one only once the pixels are loaded)."""
    buffer = io.BytesIO()
    Image.fromarray(rgb).save(buffer, format="PNG")
    data = buffer.getvalue()
    exif = Image.Exif()
    exif[0x0112] = orientation
    body = exif.tobytes()[6:]  # without the "Exif\0\0" prefix, as in a PNG chunk
    chunk = (struct.pack(">I", len(body)) + b"eXIf" + body
             + struct.pack(">I", zlib.crc32(b"eXIf" + body) & 0xFFFFFFFF))
    at = data.rindex(b"IEND") - 4 if after_pixels else data.index(b"IDAT") - 4
    path.write_bytes(data[:at] + chunk + data[at:])
    return path


@pytest.mark.parametrize("after_pixels", [False, True])
def test_png_exif_orientation_before_or_after_the_pixels(tmp_path: Path,
                                                          after_pixels: bool) -> None:
    stored = np.random.default_rng(6).integers(0, 256, (40, 72, 3), dtype=np.uint8)
    path = png_with_exif(tmp_path / "o.png", stored, 6, after_pixels=after_pixels)
    with Image.open(path) as im:
        want = np.asarray(ImageOps.exif_transpose(im).convert("RGB"))
    assert want.shape == (72, 40, 3)
    assert image_size(path) == (40, 72)
    np.testing.assert_array_equal(read_image(path), want)


def test_image_size_of_a_png_decodes_no_pixels(shared_dir: Path,
                                               monkeypatch: pytest.MonkeyPatch) -> None:
    """image_size reads headers only: PIL's getexif would decode the whole PNG (it looks for an
    eXIf chunk after the pixel data), which made every warm evaluate decode each image twice."""
    from PIL import ImageFile

    loads: list[str] = []
    original = ImageFile.ImageFile.load

    def counting_load(self: ImageFile.ImageFile) -> object:
        loads.append(str(self.format))
        return original(self)

    monkeypatch.setattr(ImageFile.ImageFile, "load", counting_load)
    assert image_size(shared_dir / PENN) == (559, 536)
    assert loads == []
