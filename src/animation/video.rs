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

use openh264::OpenH264API;
use openh264::encoder::{
    Complexity, Encoder, EncoderConfig, FrameRate, FrameType, IntraFramePeriod, RateControlMode,
    VuiConfig,
};
use openh264::formats::{RgbaSliceU8, YUVBuffer};

use crate::shade::Image;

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

/// Seconds between key frames.
const KEY_FRAME_SECONDS: f64 = 2.0;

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
        VideoFormat::Mp4 => Box::new(Mp4Writer::new(out, size, fps)?),
        VideoFormat::AnimatedPng => Box::new(ApngWriter::new(out, size, frames, fps)?),
    })
}

/// H.264 frames from OpenH264 muxed into an MP4.
struct Mp4Writer<W: Write + Seek> {
    encoder: Encoder,
    muxer: mp4::Mp4Writer<W>,
    size: [u32; 2],
    yuv: YUVBuffer,
    /// The track's time units per second, and per frame.
    timescale: u32,
    frame_duration: u32,
    frames: u64,
    track_added: bool,
}

/// The MP4's track is added once the first frame has given the stream's parameter sets.
const TRACK: u32 = 1;

impl<W: Write + Seek> Mp4Writer<W> {
    fn new(out: W, size: [u32; 2], fps: f64) -> Result<Self, String> {
        let [width, height] = size;
        let config = EncoderConfig::new()
            // Every frame is encoded: a skipped one would drop out of the video. OpenH264's
            // rate control needs to skip frames to keep a bit rate, so it is off, and each
            // frame gets the encoder's base quantiser (26, adapted per macroblock): one
            // quality throughout, whatever the frame holds.
            .skip_frames(false)
            .rate_control_mode(RateControlMode::Off)
            // One thread at the lowest complexity: the encoder runs beside the renderer,
            // whose threads want every core, and costs it least so.
            .num_threads(1)
            .complexity(Complexity::Low)
            // Analyses that rendered frames do not need: a frame's scene changes only where
            // keyframes say so, and they hold no static background to find.
            .scene_change_detect(false)
            .background_detection(false)
            .max_frame_rate(FrameRate::from_hz(fps as f32))
            .intra_frame_period(IntraFramePeriod::from_num_frames(
                (KEY_FRAME_SECONDS * fps).round().max(1.0) as u32,
            ))
            .vui(VuiConfig::bt601());
        let encoder = Encoder::with_api_config(OpenH264API::from_source(), config)
            .map_err(|e| format!("cannot start the H.264 encoder: {e}"))?;
        // A thousandth of a frame's time as the unit, so that 29.97 fps is exact.
        let frame_duration = 1000;
        let timescale = (fps * frame_duration as f64).round() as u32;
        let config = mp4::Mp4Config {
            major_brand: "isom".parse().expect("a four-letter code"),
            minor_version: 512,
            compatible_brands: ["isom", "iso2", "avc1", "mp41"]
                .iter()
                .map(|b| b.parse().expect("a four-letter code"))
                .collect(),
            // The track's own, since the muxer rounds each sample's time to the movie's.
            timescale,
        };
        let muxer = mp4::Mp4Writer::write_start(out, &config).map_err(|e| e.to_string())?;
        Ok(Mp4Writer {
            encoder,
            muxer,
            size,
            yuv: YUVBuffer::new(width as usize, height as usize),
            timescale,
            frame_duration,
            frames: 0,
            track_added: false,
        })
    }
}

/// A NAL unit without its Annex B start code (00 00 01 or 00 00 00 01).
fn strip_start_code(nal: &[u8]) -> &[u8] {
    let zeros = nal.iter().take_while(|&&b| b == 0).count();
    match nal.get(zeros) {
        Some(1) if zeros >= 2 => &nal[zeros + 1..],
        _ => nal,
    }
}

const NAL_SPS: u8 = 7;
const NAL_PPS: u8 = 8;

impl<W: Write + Seek> FrameWriter for Mp4Writer<W> {
    fn write_frame(&mut self, image: &Image) -> Result<(), String> {
        check_size(image, self.size)?;
        let dimensions = (image.width as usize, image.height as usize);
        self.yuv
            .read_rgba8(RgbaSliceU8::new(image.pixels.as_flattened(), dimensions));
        let millis = self.frames * 1000 * self.frame_duration as u64 / self.timescale as u64;
        let stream = self
            .encoder
            .encode_at(&self.yuv, openh264::Timestamp::from_millis(millis))
            .map_err(|e| format!("H.264 encoding failed at frame {}: {e}", self.frames))?;
        // MP4 keeps the parameter sets in the track's header and each picture's NAL units
        // behind a 4-byte length instead of a start code.
        let (mut sps, mut pps, mut sample) = (None, None, Vec::new());
        let layers = (0..stream.num_layers()).filter_map(|l| stream.layer(l));
        for layer in layers {
            for nal in (0..layer.nal_count()).filter_map(|n| layer.nal_unit(n)) {
                let nal = strip_start_code(nal);
                match nal.first().map(|b| b & 0x1f) {
                    None => {}
                    Some(NAL_SPS) => sps = Some(nal.to_vec()),
                    Some(NAL_PPS) => pps = Some(nal.to_vec()),
                    Some(_) => {
                        sample.extend_from_slice(&(nal.len() as u32).to_be_bytes());
                        sample.extend_from_slice(nal);
                    }
                }
            }
        }
        let is_sync = stream.frame_type() == FrameType::IDR;
        if sample.is_empty() {
            return Err(format!(
                "the H.264 encoder gave no picture for frame {}",
                self.frames
            ));
        }
        if !self.track_added {
            let (Some(seq_param_set), Some(pic_param_set)) = (sps, pps) else {
                return Err("the H.264 encoder's first frame has no parameter sets".into());
            };
            let track = mp4::TrackConfig {
                track_type: mp4::TrackType::Video,
                timescale: self.timescale,
                language: "und".into(),
                media_conf: mp4::MediaConfig::AvcConfig(mp4::AvcConfig {
                    width: self.size[0] as u16,
                    height: self.size[1] as u16,
                    seq_param_set,
                    pic_param_set,
                }),
            };
            self.muxer.add_track(&track).map_err(|e| e.to_string())?;
            self.track_added = true;
        }
        let sample = mp4::Mp4Sample {
            start_time: self.frames * self.frame_duration as u64,
            duration: self.frame_duration,
            rendering_offset: 0,
            is_sync,
            bytes: mp4::Bytes::from(sample),
        };
        self.muxer
            .write_sample(TRACK, &sample)
            .map_err(|e| e.to_string())?;
        self.frames += 1;
        Ok(())
    }

    fn finish(mut self: Box<Self>) -> Result<(), String> {
        self.muxer.write_end().map_err(|e| e.to_string())?;
        self.muxer.into_writer().flush().map_err(|e| e.to_string())
    }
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
mod tests {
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

    fn write(format: VideoFormat, size: [u32; 2], frames: usize, fps: f64) -> Vec<u8> {
        let mut out = Cursor::new(Vec::new());
        let mut writer = open_writer(format, &mut out, size, frames, fps).unwrap();
        for k in 0..frames {
            writer.write_frame(&frame(k, size)).unwrap();
        }
        writer.finish().unwrap();
        out.into_inner()
    }

    #[test]
    fn an_mp4_holds_one_h264_sample_per_frame_at_the_frame_rate() {
        let bytes = write(VideoFormat::Mp4, [160, 90], 12, 24.0);
        let size = bytes.len() as u64;
        let mut mp4 = mp4::Mp4Reader::read_header(Cursor::new(bytes), size).unwrap();
        assert_eq!(mp4.duration().as_millis(), 500);
        let track = mp4.tracks().get(&TRACK).unwrap();
        assert_eq!(track.media_type().unwrap(), mp4::MediaType::H264);
        assert_eq!((track.width(), track.height()), (160, 90));
        assert_eq!(track.sample_count(), 12);
        let first = mp4.read_sample(TRACK, 1).unwrap().unwrap();
        assert!(first.is_sync, "the video starts on a key frame");
        // Length-prefixed NAL units, end to end, with no start code left in.
        let mut rest = &first.bytes[..];
        while !rest.is_empty() {
            let length = u32::from_be_bytes(rest[..4].try_into().unwrap()) as usize;
            assert!(length > 0 && 4 + length <= rest.len());
            rest = &rest[4 + length..];
        }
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
