//! H.264 frames from OpenH264's encoder, muxed into an MP4 by the `mp4` crate: the `video`
//! feature, so that a build without it compiles no C encoder.

use std::io::{Seek, Write};

use openh264::OpenH264API;
use openh264::encoder::{
    Complexity, Encoder, EncoderConfig, FrameRate, FrameType, IntraFramePeriod, RateControlMode,
    VuiConfig,
};
use openh264::formats::{RgbaSliceU8, YUVBuffer};

use super::{FrameWriter, check_size};
use crate::pipeline::shade::Image;

/// Seconds between key frames.
const KEY_FRAME_SECONDS: f64 = 2.0;

/// H.264 frames from OpenH264 muxed into an MP4.
pub(super) struct Mp4Writer<W: Write + Seek> {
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
    pub(super) fn new(out: W, size: [u32; 2], fps: f64) -> Result<Self, String> {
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::animation::video::VideoFormat;
    use crate::animation::video::tests::write;
    use std::io::Cursor;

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
}
