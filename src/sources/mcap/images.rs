//! Camera frames: raw `sensor_msgs/Image` encodings and `CompressedImage` JPEG / PNG decoded to
//! RGB, resized on the fly with `--image-size`.

use super::*;
use crate::error::Invalid;

/// The codecs a `CompressedImage.format` may name.
pub(super) enum Codec {
    Jpeg,
    Png,
}

/// `CompressedImage.format` ("jpeg", "png", "rgb8; jpeg compressed bgr8", …) to its codec.
pub(super) fn codec(format: &str) -> std::result::Result<Codec, Invalid> {
    let f = format.to_ascii_lowercase();
    if f.contains("png") {
        Ok(Codec::Png)
    } else if f.is_empty() || f.contains("jpeg") || f.contains("jpg") {
        Ok(Codec::Jpeg)
    } else {
        Err(format!("compressed format {format:?} is neither jpeg nor png").into())
    }
}

/// Decode one image message and append it resampled to `dst` by this thread's resampler;
/// returns the source size.
pub(super) fn decode_resampled(
    s: &ImageSample,
    dst: (usize, usize),
    out: &mut Vec<u8>,
) -> std::result::Result<(usize, usize), Invalid> {
    imaging::with_resampler(dst, false, |rs| match &s.kind {
        ImageKind::Compressed { format } if matches!(codec(format)?, Codec::Jpeg) => {
            rs.jpeg(&s.data, out)
        }
        _ => rs.decode_with(|b| decode_image_into(s, b), out),
    })
}

/// Decode one image message to RGB, `(height, width, pixels)`.
pub fn decode_image(s: &ImageSample) -> std::result::Result<(usize, usize, Vec<u8>), Invalid> {
    let mut out = Vec::new();
    let (h, w) = decode_image_into(s, &mut out)?;
    Ok((h, w, out))
}

/// [`decode_image`] into a reusable buffer (replacing its contents); returns `(height, width)`
/// (see [`imaging::FrameResampler`] for why hot paths keep one).
pub fn decode_image_into(
    s: &ImageSample,
    out: &mut Vec<u8>,
) -> std::result::Result<(usize, usize), Invalid> {
    match &s.kind {
        ImageKind::Compressed { format } => match codec(format)? {
            Codec::Png => {
                let (h, w, px) = decode_png(&s.data)?;
                *out = px;
                Ok((h, w))
            }
            Codec::Jpeg => imaging::decode_jpeg_into(&s.data, out),
        },
        ImageKind::Raw {
            height,
            width,
            encoding,
            step,
        } => {
            let (h, w) = (*height, *width);
            let ch = match encoding.as_str() {
                "rgb8" | "bgr8" => 3,
                "rgba8" | "bgra8" => 4,
                "mono8" | "8UC1" => 1,
                e => {
                    return Err(format!(
                        "image encoding {e:?} is not rgb8, bgr8, rgba8, bgra8 or mono8"
                    )
                    .into());
                }
            };
            if *step < w * ch || s.data.len() < step * h.saturating_sub(1) + w * ch {
                return Err(format!(
                    "{h}x{w} {encoding} needs step ≥ {} and {} bytes; message has step {step}, {} bytes",
                    w * ch,
                    step * h,
                    s.data.len()
                ).into());
            }
            out.clear();
            out.reserve(h * w * 3);
            for r in 0..h {
                let row = &s.data[r * step..r * step + w * ch];
                match encoding.as_str() {
                    "rgb8" => out.extend_from_slice(row),
                    "bgr8" => row
                        .chunks_exact(3)
                        .for_each(|p| out.extend_from_slice(&[p[2], p[1], p[0]])),
                    "rgba8" => row
                        .chunks_exact(4)
                        .for_each(|p| out.extend_from_slice(&p[..3])),
                    "bgra8" => row
                        .chunks_exact(4)
                        .for_each(|p| out.extend_from_slice(&[p[2], p[1], p[0]])),
                    _ => row
                        .iter()
                        .for_each(|v| out.extend_from_slice(&[*v, *v, *v])),
                }
            }
            Ok((h, w))
        }
    }
}

pub(super) fn decode_png(data: &[u8]) -> std::result::Result<(usize, usize, Vec<u8>), Invalid> {
    let mut dec = png::Decoder::new(std::io::Cursor::new(data));
    dec.set_transformations(png::Transformations::EXPAND | png::Transformations::STRIP_16);
    let mut reader = dec.read_info().map_err(|e| format!("PNG: {e}"))?;
    let mut buf = vec![0; reader.output_buffer_size().ok_or("PNG: image too large")?];
    let info = reader
        .next_frame(&mut buf)
        .map_err(|e| format!("PNG: {e}"))?;
    let (w, h) = (info.width as usize, info.height as usize);
    let px = &buf[..info.buffer_size()];
    let out = match info.color_type {
        png::ColorType::Rgb => px.to_vec(),
        png::ColorType::Rgba => px
            .chunks_exact(4)
            .flat_map(|p| [p[0], p[1], p[2]])
            .collect(),
        png::ColorType::Grayscale => px.iter().flat_map(|v| [*v, *v, *v]).collect(),
        png::ColorType::GrayscaleAlpha => px
            .chunks_exact(2)
            .flat_map(|p| [p[0], p[0], p[0]])
            .collect(),
        png::ColorType::Indexed => return Err("PNG: indexed colour after expansion".into()),
    };
    Ok((h, w, out))
}
