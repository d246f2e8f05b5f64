//! Reader of ALOHA / ACT episode files (`episode_<i>.hdf5`, `reference/formats.md` §2): raw and
//! JPEG-compressed images, 7 or 14 dof. Declines anything that is not such a file, quickly.

use std::path::Path;

use hdf5_pure::{DType, File};
use rayon::prelude::*;
use serde::Serialize;

use crate::episode::{Annotation, Camera, Episode, Matrix};
use crate::error::{Error, H5Context, Result};
use crate::imaging;

/// Which arm(s) of a bimanual recording to keep.
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Eq,
    clap::ValueEnum,
    Serialize,
    serde::Deserialize,
    schemars::JsonSchema,
)]
#[serde(rename_all = "lowercase")]
pub enum ArmSelect {
    Left,
    Right,
    Both,
}

pub use crate::episode::ARM_JOINTS;

/// How to read episodes.
#[derive(Debug, Clone)]
pub struct ReadOptions {
    pub arm: ArmSelect,
    /// Cameras to keep, in order; `None` = every camera in the file (name order).
    pub cameras: Option<Vec<String>>,
    /// Resize images to `(height, width)`.
    pub image_size: Option<(usize, usize)>,
    /// Frames decoded per HDF5 read (bounds memory; one chunk row per frame in ALOHA files).
    pub frames_per_read: usize,
}

/// One camera as stored.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CameraInfo {
    pub name: String,
    pub compressed: bool,
    /// Stored shape: `[T, H, W, 3]` raw, `[T, padded_bytes]` compressed.
    pub shape: Vec<u64>,
}

/// The structure of an episode file, read without loading its data.
#[derive(Debug, Clone, Serialize)]
pub struct AlohaInfo {
    pub frames: usize,
    pub dof: usize,
    pub has_qvel: bool,
    pub has_effort: bool,
    pub sim: Option<bool>,
    pub compress: Option<bool>,
    pub cameras: Vec<CameraInfo>,
}

fn open(path: &Path) -> Result<File> {
    match hdf5_pure::is_hdf5(path) {
        Ok(true) => {}
        Ok(false) => {
            return Err(Error::input(
                path,
                "file",
                "not an HDF5 file (no HDF5 signature)",
            ));
        }
        Err(e) => return Err(Error::io(path, e)),
    }
    let f = File::open_streaming(path).map_err(|e| {
        Error::input(
            path,
            "file",
            format!("cannot be read as HDF5 (truncated or corrupt?): {e}"),
        )
    })?;
    // A file cut short still has a valid superblock; its end-of-file address says how long it
    // was written, so a short file is reported as truncated rather than as missing datasets.
    let written = f.superblock().eof_address;
    let actual = std::fs::metadata(path)
        .map_err(|e| Error::io(path, e))?
        .len();
    if written > actual {
        return Err(Error::input(
            path,
            "file",
            format!("truncated: {actual} bytes on disk but the HDF5 superblock records {written}"),
        ));
    }
    Ok(f)
}

/// "missing dataset" when the name resolves to nothing, the reader's own words otherwise.
fn lookup_error(path: &Path, field: &str, e: hdf5_pure::Error) -> Error {
    let text = e.to_string();
    if text.contains("not found") {
        Error::input(path, field, "missing dataset")
    } else {
        Error::input(path, field, format!("unreadable: {text}"))
    }
}

fn bool_attr(v: &hdf5_pure::AttrValue) -> Option<bool> {
    v.as_i64()
        .map(|x| x != 0)
        .or_else(|| v.as_u64().map(|x| x != 0))
}

/// Read the structure of an episode file.
pub fn info(path: &Path) -> Result<AlohaInfo> {
    info_of(&open(path)?, path)
}

/// The structure of the already opened episode file `f` (read from `path`).
fn info_of(f: &File, path: &Path) -> Result<AlohaInfo> {
    let qpos = f
        .dataset("observations/qpos")
        .map_err(|e| lookup_error(path, "/observations/qpos", e))?;
    let shape = qpos.shape().h5(path, "/observations/qpos")?;
    if shape.len() != 2 {
        return Err(Error::input(
            path,
            "/observations/qpos",
            format!("expected a (T, dof) array, found shape {shape:?}"),
        ));
    }
    let (frames, dof) = (shape[0] as usize, shape[1] as usize);
    crate::episode::check_budget(frames, &[])
        .map_err(|c| Error::input(path, "/observations/qpos", c))?;
    let attrs = f.root().attrs().h5(path, "/ (attributes)")?;
    let mut cameras = Vec::new();
    let images = match f.group("observations/images") {
        Ok(g) => Some(g),
        Err(e) if e.to_string().contains("not found") => None,
        // A damaged group header is an error, never "no cameras".
        Err(e) => return Err(lookup_error(path, "/observations/images", e)),
    };
    if let Some(g) = images {
        let mut names = g.datasets().h5(path, "/observations/images")?;
        names.sort();
        for name in names {
            let field = format!("/observations/images/{name}");
            crate::episode::check_name(&name)
                .map_err(|why| Error::input(path, &field, format!("camera name {why}")))?;
            let ds = f.dataset(&field[1..]).h5(path, &field)?;
            let shape = ds.shape().h5(path, &field)?;
            let compressed = match shape.len() {
                2 if shape[1] as usize <= crate::episode::MAX_STORED_FRAME_BYTES => true,
                2 => {
                    return Err(Error::input(
                        path,
                        &field,
                        format!(
                            "declares {} bytes per stored frame, more than {}",
                            shape[1],
                            crate::episode::MAX_STORED_FRAME_BYTES
                        ),
                    ));
                }
                4 if shape[3] == 3 => {
                    let side = |x: u64| x as usize;
                    crate::episode::check_budget(1, &[(side(shape[1]), side(shape[2]))])
                        .map_err(|c| Error::input(path, &field, c))?;
                    false
                }
                _ => {
                    return Err(Error::input(
                        path,
                        &field,
                        format!(
                            "expected (T, H, W, 3) raw or (T, bytes) JPEG frames, found shape {shape:?}"
                        ),
                    ));
                }
            };
            cameras.push(CameraInfo {
                name,
                compressed,
                shape,
            });
        }
    }
    Ok(AlohaInfo {
        frames,
        dof,
        has_qvel: f.dataset("observations/qvel").is_ok(),
        has_effort: f.dataset("observations/effort").is_ok(),
        sim: attrs.get("sim").and_then(bool_attr),
        compress: attrs.get("compress").and_then(bool_attr),
        cameras,
    })
}

/// Read a `(T, dof)` float dataset, checking shape and finiteness.
fn read_matrix(f: &File, path: &Path, name: &str, frames: usize, dof: usize) -> Result<Matrix> {
    let field = format!("/{name}");
    let ds = f.dataset(name).map_err(|e| lookup_error(path, &field, e))?;
    let shape = ds.shape().h5(path, &field)?;
    if shape.len() != 2 {
        return Err(Error::input(
            path,
            &field,
            format!("expected a 2-D (T, {dof}) array, found shape {shape:?}"),
        ));
    }
    if shape[1] as usize != dof {
        return Err(Error::input(
            path,
            &field,
            format!(
                "width {} does not match /observations/qpos width {dof}",
                shape[1]
            ),
        ));
    }
    if shape[0] as usize != frames {
        return Err(Error::input(
            path,
            &field,
            format!(
                "has {} frames but /observations/qpos has {frames}",
                shape[0]
            ),
        ));
    }
    match ds.dtype().h5(path, &field)? {
        DType::F32 | DType::F64 => {}
        other => {
            return Err(Error::input(
                path,
                &field,
                format!("expected floating-point values, found {other:?}"),
            ));
        }
    }
    let data = ds.read_f32().h5(path, &field)?;
    if let Some(why) = crate::episode::non_finite(&data, dof) {
        return Err(Error::input(path, &field, why));
    }
    Ok(Matrix::new(frames, dof, data))
}

/// Read one episode: joints (arm-selected), and the chosen cameras decoded and resized.
pub fn read(
    path: &Path,
    opts: &ReadOptions,
    source: String,
    sha256: String,
    annotation: Annotation,
) -> Result<Episode> {
    let f = open(path)?;
    let inf = info_of(&f, path)?;
    let (frames, dof) = (inf.frames, inf.dof);
    if dof != 7 && dof != 14 {
        return Err(Error::input(
            path,
            "/observations/qpos",
            format!("width {dof} is neither 7 (one arm) nor 14 (two arms)"),
        ));
    }
    if frames == 0 {
        return Err(Error::input(path, "/observations/qpos", "has no frames"));
    }
    let cols = match (dof, opts.arm) {
        (14, ArmSelect::Left) => 0..7,
        (14, ArmSelect::Right) => 7..14,
        (14, ArmSelect::Both) => 0..14,
        (7, ArmSelect::Both) | (7, ArmSelect::Left) | (7, ArmSelect::Right) => 0..7,
        _ => unreachable!("dof checked above"),
    };
    let sel = |m: Matrix| {
        if cols.len() == dof {
            m
        } else {
            m.columns(cols.clone())
        }
    };
    let qpos = sel(read_matrix(&f, path, "observations/qpos", frames, dof)?);
    let action = sel(read_matrix(&f, path, "action", frames, dof)?);
    let qvel = if inf.has_qvel {
        Some(sel(read_matrix(
            &f,
            path,
            "observations/qvel",
            frames,
            dof,
        )?))
    } else {
        None
    };
    let effort = if inf.has_effort {
        Some(sel(read_matrix(
            &f,
            path,
            "observations/effort",
            frames,
            dof,
        )?))
    } else {
        None
    };

    let wanted = wanted_cameras(&inf, opts, path)?;
    // The decoded frames of every camera must fit the episode budget (JPEG sizes come from
    // each camera's first frame, read in read_camera).
    let raw_sizes: Vec<(usize, usize)> = wanted
        .iter()
        .map(|c| match opts.image_size {
            Some(s) => s,
            None if c.compressed => (1, 1),
            None => (c.shape[1] as usize, c.shape[2] as usize),
        })
        .collect();
    crate::episode::check_budget(frames, &raw_sizes)
        .map_err(|c| Error::input(path, "/observations/images", c))?;
    let mut cameras = Vec::with_capacity(wanted.len());
    for cam in wanted {
        cameras.push(read_camera(&f, path, cam, frames, opts)?);
    }
    Ok(Episode {
        source,
        source_sha256: sha256,
        annotation,
        qpos,
        qvel,
        effort,
        action,
        cameras,
        recording: None,
    })
}

/// The cameras `opts` asks for (all of the episode's when it names none), or an error naming
/// one the episode lacks and listing those it has.
fn wanted_cameras<'a>(
    inf: &'a AlohaInfo,
    opts: &ReadOptions,
    path: &Path,
) -> Result<Vec<&'a CameraInfo>> {
    let Some(names) = &opts.cameras else {
        return Ok(inf.cameras.iter().collect());
    };
    names
        .iter()
        .map(|n| {
            inf.cameras.iter().find(|c| &c.name == n).ok_or_else(|| {
                let have: Vec<&str> = inf.cameras.iter().map(|c| c.name.as_str()).collect();
                Error::input(
                    path,
                    format!("/observations/images/{n}"),
                    format!(
                        "camera not in this episode (it has: {})",
                        if have.is_empty() {
                            "none".to_string()
                        } else {
                            have.join(", ")
                        }
                    ),
                )
            })
        })
        .collect()
}

fn read_camera(
    f: &File,
    path: &Path,
    cam: &CameraInfo,
    frames: usize,
    opts: &ReadOptions,
) -> Result<Camera> {
    let field = format!("/observations/images/{}", cam.name);
    if cam.shape[0] as usize != frames {
        return Err(Error::input(
            path,
            &field,
            format!(
                "has {} frames but /observations/qpos has {frames}",
                cam.shape[0]
            ),
        ));
    }
    let ds = f.dataset(&field[1..]).h5(path, &field)?;
    if ds.dtype().h5(path, &field)? != DType::U8 {
        return Err(Error::input(path, &field, "expected uint8 image data"));
    }
    let step = opts.frames_per_read.max(1);
    let stride = cam.shape[1..].iter().product::<u64>() as usize;
    let read_block = |start: usize, count: usize| {
        ds.read_raw_rows(start as u64, count as u64).h5(
            path,
            &format!("{field} (frames {start}..{})", start + count),
        )
    };
    // Source frame size: from the shape (raw) or the first frame's JPEG header.
    let src = if cam.compressed {
        let first = read_block(0, 1)?;
        imaging::jpeg_size(&first)
            .map_err(|e| Error::input(path, &field, format!("frame 0: {e}")))?
    } else {
        (cam.shape[1] as usize, cam.shape[2] as usize)
    };
    let dst = opts.image_size.unwrap_or(src);
    crate::episode::check_budget(1, &[src])
        .and_then(|()| crate::episode::check_budget(frames, &[dst]))
        .map_err(|c| Error::input(path, &field, c))?;
    let mut out: Vec<u8> = Vec::with_capacity(frames * dst.0 * dst.1 * 3);
    let mut start = 0;
    while start < frames {
        let count = step.min(frames - start);
        let raw = read_block(start, count)?;
        // Frames decode and resample in parallel; collected in order, so bytes never depend
        // on the thread count.
        let block: Vec<Result<Vec<u8>>> = (0..count)
            .into_par_iter()
            .map(|k| {
                let t = start + k;
                let buf = &raw[k * stride..(k + 1) * stride];
                let mut o = Vec::with_capacity(dst.0 * dst.1 * 3);
                imaging::with_resampler(dst, cam.compressed, |rs| {
                    if !cam.compressed {
                        rs.resize(buf, src, &mut o);
                        return Ok(());
                    }
                    let hw = rs
                        .jpeg(buf, &mut o)
                        .map_err(|e| Error::input(path, &field, format!("frame {t}: {e}")))?;
                    if hw != src {
                        return Err(Error::input(
                            path,
                            &field,
                            format!(
                                "frame {t} is {}x{} but frame 0 is {}x{}",
                                hw.0, hw.1, src.0, src.1
                            ),
                        ));
                    }
                    Ok(())
                })?;
                Ok(o)
            })
            .collect();
        for f in block {
            out.extend_from_slice(&f?);
        }
        start += count;
    }
    Ok(Camera {
        name: cam.name.clone(),
        height: dst.0,
        width: dst.1,
        frames: out,
    })
}

/// The ALOHA HDF5 episode format as a [`super::Source`].
pub struct AlohaHdf5;

impl super::Source for AlohaHdf5 {
    fn name(&self) -> &'static str {
        "aloha_episode"
    }

    fn extensions(&self) -> &'static [&'static str] {
        &["hdf5", "h5"]
    }

    fn sniff(&self, head: &[u8]) -> bool {
        head.starts_with(b"\x89HDF\r\n\x1a\n")
    }

    fn read(
        &self,
        path: &Path,
        _window: Option<super::StampRange>,
        opts: &super::SourceOptions,
        source: String,
        annotation: Annotation,
    ) -> Result<Episode> {
        let sha = crate::fsutil::sha256_file(path)?;
        read(path, &opts.read, source, sha, annotation)
    }

    fn frames(
        &self,
        path: &Path,
        _window: Option<super::StampRange>,
        _opts: &super::SourceOptions,
    ) -> Result<usize> {
        Ok(info(path)?.frames)
    }

    fn inspect(&self, path: &Path) -> Result<serde_json::Value> {
        Ok(serde_json::json!({"kind": self.name(), "path": path, "episode": info(path)?}))
    }
}
