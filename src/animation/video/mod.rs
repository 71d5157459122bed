//! The files an animation is written to, each fed its frames one at a time and in order:
//! an MP4 holding H.264 (OpenH264's encoder, the `mp4` crate's muxer; no ffmpeg), or an
//! animated PNG for short loops.
//!
//! Rules: every frame has the size the writer was opened with; a writer is finished once,
//! after its last frame, and only a finished writer has written a whole file. Both write
//! to any `Write + Seek`, so the caller decides where the bytes go (a temporary file that
//! is renamed once finished, see [`super::export`]).
//!
//! The MP4's video is H.264 constrained baseline, 4:2:0 (yuv420p), BT.601 limited range
//! (the colour conversion OpenH264 does, and what the stream's VUI says), with a key frame
//! every two seconds so that players can seek, and one sample per frame at exactly 1 / fps
//! seconds (fps to a thousandth): the stream plays in common players as it is.

use std::io::{Seek, Write};
use std::path::Path;

use crate::pipeline::shade::Image;

#[cfg(feature = "video")]
mod h264;

/// What kind of file an animation is written to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum VideoFormat {
    /// H.264 in MP4 (`.mp4`, `.m4v`).
    Mp4,
    /// An animated PNG (`.png`, `.apng`): lossless, for short loops.
    AnimatedPng,
}

/// The largest frame OpenH264 encodes (its levels stop at 5.2).
pub const MP4_MAX_SIZE: [u32; 2] = [3840, 2160];

impl VideoFormat {
    /// The format that `path`'s extension names, if any.
    pub fn of_path(path: &Path) -> Option<VideoFormat> {
        let extension = path.extension()?.to_str()?.to_ascii_lowercase();
        match extension.as_str() {
            "mp4" | "m4v" => Some(VideoFormat::Mp4),
            "png" | "apng" => Some(VideoFormat::AnimatedPng),
            _ => None,
        }
    }

    /// Why frames of `size` cannot be written in this format, if they cannot.
    pub fn size_problem(self, [width, height]: [u32; 2]) -> Option<String> {
        match self {
            VideoFormat::Mp4 if width % 2 == 1 || height % 2 == 1 => Some(format!(
                "H.264 needs an even width and height, got {width} x {height}"
            )),
            VideoFormat::Mp4
                if width.max(height) > MP4_MAX_SIZE[0] || width.min(height) > MP4_MAX_SIZE[1] =>
            {
                Some(format!(
                    "H.264 frames here are at most {} x {} (or {} x {}), got {width} x {height}",
                    MP4_MAX_SIZE[0], MP4_MAX_SIZE[1], MP4_MAX_SIZE[1], MP4_MAX_SIZE[0]
                ))
            }
            _ => None,
        }
    }
}

/// Something frames are written to, in order.
pub trait FrameWriter {
    fn write_frame(&mut self, image: &Image) -> Result<(), String>;
    /// Completes the file after the last frame.
    fn finish(self: Box<Self>) -> Result<(), String>;
}

/// A writer of `frames` frames of `size` at `fps` frames a second in `format` to `out`.
pub fn open_writer<'w, W: Write + Seek + 'w>(
    format: VideoFormat,
    out: W,
    size: [u32; 2],
    frames: usize,
    fps: f64,
) -> Result<Box<dyn FrameWriter + 'w>, String> {
    if let Some(problem) = format.size_problem(size) {
        return Err(problem);
    }
    Ok(match format {
        #[cfg(feature = "video")]
        VideoFormat::Mp4 => Box::new(h264::Mp4Writer::new(out, size, fps)?),
        #[cfg(not(feature = "video"))]
        VideoFormat::Mp4 => {
            let _ = (out, fps);
            return Err(
                "this build of demray writes no MP4 (built without its `video` feature); \
                 name a .png file for an animated PNG"
                    .to_string(),
            );
        }
        VideoFormat::AnimatedPng => Box::new(ApngWriter::new(out, size, frames, fps)?),
    })
}

/// An animated PNG that loops for ever.
struct ApngWriter<W: Write> {
    writer: png::Writer<W>,
    size: [u32; 2],
}

impl<W: Write> ApngWriter<W> {
    fn new(out: W, size: [u32; 2], frames: usize, fps: f64) -> Result<Self, String> {
        let frames = u32::try_from(frames).map_err(|_| "too many frames for a PNG".to_string())?;
        let mut encoder = png::Encoder::new(out, size[0], size[1]);
        encoder.set_color(png::ColorType::Rgba);
        encoder.set_depth(png::BitDepth::Eight);
        let error = |e: png::EncodingError| e.to_string();
        encoder.set_animated(frames, 0).map_err(error)?;
        let (numerator, denominator) = frame_delay(fps);
        encoder
            .set_frame_delay(numerator, denominator)
            .map_err(error)?;
        let writer = encoder.write_header().map_err(error)?;
        Ok(ApngWriter { writer, size })
    }
}

/// A frame's time, 1 / fps seconds, as the fraction an animated PNG stores (16 bits each).
fn frame_delay(fps: f64) -> (u16, u16) {
    if fps.fract() == 0.0 && fps <= u16::MAX as f64 {
        (1, fps as u16)
    } else {
        (
            100,
            (fps * 100.0).round().clamp(1.0, u16::MAX as f64) as u16,
        )
    }
}

impl<W: Write> FrameWriter for ApngWriter<W> {
    fn write_frame(&mut self, image: &Image) -> Result<(), String> {
        check_size(image, self.size)?;
        self.writer
            .write_image_data(image.pixels.as_flattened())
            .map_err(|e| e.to_string())
    }

    fn finish(self: Box<Self>) -> Result<(), String> {
        self.writer.finish().map_err(|e| e.to_string())
    }
}

fn check_size(image: &Image, size: [u32; 2]) -> Result<(), String> {
    if [image.width, image.height] == size {
        Ok(())
    } else {
        Err(format!(
            "a frame of {} x {} in a video of {} x {}",
            image.width, image.height, size[0], size[1]
        ))
    }
}

#[cfg(test)]
pub(super) mod tests {
    use super::*;
    use std::io::Cursor;

    /// A moving gradient, so that the encoder has something to predict.
    fn frame(k: usize, [w, h]: [u32; 2]) -> Image {
        let pixels = (0..w * h)
            .map(|i| {
                let (x, y) = ((i % w) as usize, (i / w) as usize);
                [(x + 3 * k) as u8, (y * 2) as u8, ((x + y) / 2) as u8, 255]
            })
            .collect();
        Image {
            width: w,
            height: h,
            pixels,
        }
    }

    pub(super) fn write(format: VideoFormat, size: [u32; 2], frames: usize, fps: f64) -> Vec<u8> {
        let mut out = Cursor::new(Vec::new());
        let mut writer = open_writer(format, &mut out, size, frames, fps).unwrap();
        for k in 0..frames {
            writer.write_frame(&frame(k, size)).unwrap();
        }
        writer.finish().unwrap();
        out.into_inner()
    }

    #[test]
    fn an_animated_png_holds_every_frame_and_loops() {
        let bytes = write(VideoFormat::AnimatedPng, [33, 17], 5, 12.5);
        let reader = png::Decoder::new(Cursor::new(bytes)).read_info().unwrap();
        let control = reader.info().animation_control.unwrap();
        assert_eq!((control.num_frames, control.num_plays), (5, 0));
        let frame = reader.info().frame_control.unwrap();
        assert_eq!((frame.delay_num, frame.delay_den), (100, 1250));
    }

    #[test]
    fn sizes_h264_cannot_take_are_refused_before_any_work() {
        let mut out = Cursor::new(Vec::new());
        let odd = open_writer(VideoFormat::Mp4, &mut out, [161, 90], 2, 24.0);
        assert!(odd.err().unwrap().contains("even width and height"));
        let huge = VideoFormat::Mp4.size_problem([4096, 2160]);
        assert!(huge.unwrap().contains("at most 3840 x 2160"));
        assert_eq!(VideoFormat::AnimatedPng.size_problem([161, 91]), None);
        assert_eq!(
            VideoFormat::of_path(Path::new("a/b.MP4")),
            Some(VideoFormat::Mp4)
        );
        assert_eq!(
            VideoFormat::of_path(Path::new("loop.apng")),
            Some(VideoFormat::AnimatedPng)
        );
        assert_eq!(VideoFormat::of_path(Path::new("out.gif")), None);
    }
}
